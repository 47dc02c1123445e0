//! rcl's logging conventions, without a ROS stack: the logger name of a node
//! and where a record was written.

/// Where a log record was written: what rcutils puts in `rcl_interfaces/Log`'s
/// `file`, `function` and `line`. Made by [`log_site!`](crate::log_site) at the
/// place of the call.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LogSite {
    /// Source file, as `file!()` gives it.
    pub file: &'static str,
    /// The enclosing function, as a Rust path (`controller::fly`,
    /// `quad_node_core::plant::PlantCore::on_command`): Rust has no `__func__`,
    /// so it is the type name of a function item declared inside it.
    pub function: &'static str,
    /// Line, as `line!()` gives it.
    pub line: u32,
}

/// The [`LogSite`] of the place where it stands.
#[macro_export]
macro_rules! log_site {
    () => {
        $crate::logging::LogSite {
            file: ::core::file!(),
            function: $crate::logging::enclosing_function({
                fn here() {}
                ::core::any::type_name_of_val(&here)
            }),
            line: ::core::line!(),
        }
    };
}

/// The name of the function around `here`, from the type name of a function
/// item `here` declared in it (`a::b::f::here`, or `a::b::f::{{closure}}::here`
/// inside a closure or an async block): the path without those suffixes.
pub fn enclosing_function(here: &'static str) -> &'static str {
    let mut name = here.strip_suffix("::here").unwrap_or(here);
    while let Some(outer) = name.strip_suffix("::{{closure}}") {
        name = outer;
    }
    name
}

/// The logger name rcl gives a node (`rcl_create_node_logger_name`): the node
/// name in the root namespace, else the namespace without its leading `/`,
/// each `/` replaced by `.`, then `.` and the node name: `/uav9` `reference`
/// logs as `uav9.reference`, `/a/b` `c` as `a.b.c`.
pub fn node_logger_name(namespace: &str, node_name: &str) -> String {
    let inner = namespace.trim_start_matches('/').trim_end_matches('/');
    if inner.is_empty() {
        node_name.to_owned()
    } else {
        format!("{}.{node_name}", inner.replace('/', "."))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn logger_names_follow_rcl() {
        assert_eq!(node_logger_name("/", "controller"), "controller");
        assert_eq!(node_logger_name("", "controller"), "controller");
        assert_eq!(node_logger_name("/uav9", "reference"), "uav9.reference");
        assert_eq!(node_logger_name("/a/b", "c"), "a.b.c");
    }

    fn a_function_of_ours() -> LogSite {
        crate::log_site!()
    }

    #[test]
    fn a_log_site_names_the_function_file_and_line_it_stands_in() {
        let site = a_function_of_ours();
        assert_eq!(site.function, "ros2_common::logging::tests::a_function_of_ours");
        assert!(site.file.ends_with("logging.rs"), "{}", site.file);
        let source = include_str!("logging.rs");
        let line = source.lines().nth(site.line as usize - 1).unwrap_or_default();
        assert!(line.contains("crate::log_site!()"), "line {}: {line}", site.line);
        let site_of = || crate::log_site!();
        let in_closure = site_of();
        assert_eq!(
            in_closure.function,
            "ros2_common::logging::tests::a_log_site_names_the_function_file_and_line_it_stands_in"
        );
    }
}
