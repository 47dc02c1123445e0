//! DDS Security (SROS2), chosen as rcl chooses it: by the environment and the
//! `--enclave` argument, opt-in.
//!
//! - `ROS_SECURITY_ENABLE=true` (exactly) turns it on; anything else leaves the
//!   nodes exactly as they are without it.
//! - `ROS_SECURITY_STRATEGY=Enforce` refuses to start without a usable enclave;
//!   anything else is `Permissive`: a missing keystore or enclave is said in a
//!   warning and the node runs unsecured (rcl's rule).
//! - `ROS_SECURITY_KEYSTORE` is the keystore; the enclave is
//!   `ROS_SECURITY_ENCLAVE_OVERRIDE`, else `--ros-args --enclave /NAME`, else `/`;
//!   its folder is `KEYSTORE/enclaves/NAME`, holding the six files of the SROS2
//!   layout ([`ENCLAVE_FILES`]).
//!
//! What this module decides is pure (the environment is passed in); the DDS
//! participant is configured from it in [`crate::session`].

use std::path::{Path, PathBuf};

/// The files an enclave folder must hold (rmw_dds_common's names).
pub const ENCLAVE_FILES: [&str; 6] = [
    "identity_ca.cert.pem",
    "cert.pem",
    "key.pem",
    "permissions_ca.cert.pem",
    "governance.p7s",
    "permissions.p7s",
];

/// What an unusable security set-up does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Strategy {
    /// Refuse to start.
    Enforce,
    /// Warn and run unsecured.
    Permissive,
}

/// The security variables of the environment.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SecurityEnv {
    /// `ROS_SECURITY_ENABLE`.
    pub enable: Option<String>,
    /// `ROS_SECURITY_STRATEGY`.
    pub strategy: Option<String>,
    /// `ROS_SECURITY_KEYSTORE`.
    pub keystore: Option<String>,
    /// `ROS_SECURITY_ENCLAVE_OVERRIDE`.
    pub enclave_override: Option<String>,
}

impl SecurityEnv {
    /// The variables of this process.
    pub fn from_process() -> Self {
        let var = |name| std::env::var(name).ok();
        Self {
            enable: var("ROS_SECURITY_ENABLE"),
            strategy: var("ROS_SECURITY_STRATEGY"),
            keystore: var("ROS_SECURITY_KEYSTORE"),
            enclave_override: var("ROS_SECURITY_ENCLAVE_OVERRIDE"),
        }
    }
}

/// How the node's participant is secured.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Security {
    /// `ROS_SECURITY_ENABLE` is not `true`: no DDS Security.
    Off,
    /// Security on, with this enclave.
    Enclave {
        /// The enclave's name (`/plant`).
        name: String,
        /// Its folder, every file of [`ENCLAVE_FILES`] in it.
        dir: PathBuf,
        /// The strategy it was chosen under.
        strategy: Strategy,
    },
    /// Security asked for, permissive, but not usable: the node runs
    /// unsecured, and says why.
    PermissiveUnsecured {
        /// Why (for the warning).
        why: String,
    },
}

/// Why a node refuses to start (Enforce).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SecurityError {
    /// No keystore given.
    #[error("ROS_SECURITY_ENABLE=true and ROS_SECURITY_STRATEGY=Enforce, but ROS_SECURITY_KEYSTORE is not set")]
    NoKeystore,
    /// An enclave name that is not an absolute path of plain names.
    #[error(
        "enclave {0:?}: not an enclave name (an absolute path of letters, digits and _, such as /plant or /uav1/plant)"
    )]
    BadEnclaveName(String),
    /// A file missing from the enclave.
    #[error(
        "ROS_SECURITY_STRATEGY=Enforce: enclave {enclave} has no {file} (looked for {path}); create it with \
         scripts/sros2-keystore.sh or `ros2 security create_enclave`"
    )]
    MissingFile {
        /// The enclave's name.
        enclave: String,
        /// The file's name.
        file: &'static str,
        /// Where it was looked for.
        path: PathBuf,
    },
}

/// The enclave name's folder under `keystore/enclaves`, checked: an absolute
/// path of plain names (`..`, empty parts and other characters are refused, so
/// a name cannot leave the keystore).
fn enclave_dir(keystore: &Path, name: &str) -> Result<PathBuf, SecurityError> {
    let bad = || SecurityError::BadEnclaveName(name.to_owned());
    let rest = name.strip_prefix('/').ok_or_else(bad)?;
    let mut dir = keystore.join("enclaves");
    if rest.is_empty() {
        return Ok(dir);
    }
    for part in rest.split('/') {
        if part.is_empty() || !part.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(bad());
        }
        dir.push(part);
    }
    Ok(dir)
}

/// What `env` and `--enclave` (`enclave_arg`) ask for.
///
/// # Errors
/// Under Enforce: no keystore, a bad enclave name, or a missing file (named).
/// A bad enclave name is refused under either strategy.
pub fn resolve(env: &SecurityEnv, enclave_arg: Option<&str>) -> Result<Security, SecurityError> {
    if env.enable.as_deref() != Some("true") {
        return Ok(Security::Off);
    }
    let strategy = match env.strategy.as_deref() {
        Some("Enforce") => Strategy::Enforce,
        _ => Strategy::Permissive,
    };
    let name = env
        .enclave_override
        .as_deref()
        .or(enclave_arg)
        .unwrap_or("/")
        .to_owned();
    let Some(keystore) = env.keystore.as_deref().filter(|k| !k.is_empty()) else {
        return match strategy {
            Strategy::Enforce => Err(SecurityError::NoKeystore),
            Strategy::Permissive => Ok(Security::PermissiveUnsecured {
                why: "ROS_SECURITY_ENABLE=true but ROS_SECURITY_KEYSTORE is not set (Permissive: running unsecured)"
                    .into(),
            }),
        };
    };
    let dir = enclave_dir(Path::new(keystore), &name)?;
    for file in ENCLAVE_FILES {
        let path = dir.join(file);
        if !path.is_file() {
            return match strategy {
                Strategy::Enforce => Err(SecurityError::MissingFile {
                    enclave: name,
                    file,
                    path,
                }),
                Strategy::Permissive => Ok(Security::PermissiveUnsecured {
                    why: format!(
                        "enclave {name} has no {file} (looked for {}); Permissive: running unsecured",
                        path.display()
                    ),
                }),
            };
        }
    }
    Ok(Security::Enclave { name, dir, strategy })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env(enable: &str, strategy: &str, keystore: Option<&Path>) -> SecurityEnv {
        SecurityEnv {
            enable: Some(enable.into()),
            strategy: Some(strategy.into()),
            keystore: keystore.map(|k| k.display().to_string()),
            enclave_override: None,
        }
    }

    fn keystore_with(enclave: &str, files: &[&str]) -> PathBuf {
        let root = std::env::temp_dir().join(format!(
            "ros2-edge-security-{}-{}",
            std::process::id(),
            enclave.replace('/', "_")
        ));
        let _ = std::fs::remove_dir_all(&root);
        let dir = enclave_dir(&root, enclave).expect("a valid name");
        std::fs::create_dir_all(&dir).expect("dir");
        for f in files {
            std::fs::write(dir.join(f), "x").expect("file");
        }
        root
    }

    #[test]
    fn security_is_off_unless_enable_is_exactly_true() {
        for enable in [None, Some("false"), Some("True"), Some("1"), Some("")] {
            let env = SecurityEnv {
                enable: enable.map(Into::into),
                strategy: Some("Enforce".into()),
                ..SecurityEnv::default()
            };
            assert_eq!(resolve(&env, Some("/plant")), Ok(Security::Off), "{enable:?}");
        }
    }

    #[test]
    fn security_enforce_refuses_without_keystore_or_with_a_missing_file_naming_it() {
        assert_eq!(
            resolve(&env("true", "Enforce", None), None),
            Err(SecurityError::NoKeystore)
        );
        let root = keystore_with("/plant", &ENCLAVE_FILES[..5]);
        let error = resolve(&env("true", "Enforce", Some(&root)), Some("/plant")).expect_err("refused");
        assert!(
            matches!(
                &error,
                SecurityError::MissingFile {
                    file: "permissions.p7s",
                    ..
                }
            ),
            "{error}"
        );
        assert!(error.to_string().contains("permissions.p7s"), "{error}");
        // Another enclave's folder does not exist at all: its first file is named.
        let error = resolve(&env("true", "Enforce", Some(&root)), Some("/controller")).expect_err("refused");
        assert!(error.to_string().contains("identity_ca.cert.pem"), "{error}");
        let _ = std::fs::remove_dir_all(root);
    }

    #[test]
    fn security_permissive_runs_unsecured_and_says_why() {
        let Ok(Security::PermissiveUnsecured { why }) = resolve(&env("true", "Permissive", None), None) else {
            panic!("permissive without a keystore runs unsecured");
        };
        assert!(why.contains("ROS_SECURITY_KEYSTORE"), "{why}");
        let root = keystore_with("/reference", &[]);
        let got = resolve(&env("true", "anything", Some(&root)), Some("/reference"));
        assert!(matches!(got, Ok(Security::PermissiveUnsecured { .. })), "{got:?}");
        let _ = std::fs::remove_dir_all(root);
    }

    #[test]
    fn security_finds_the_enclave_of_the_override_the_argument_or_the_root() {
        let root = keystore_with("/uav1/plant", &ENCLAVE_FILES);
        let found = resolve(&env("true", "Enforce", Some(&root)), Some("/uav1/plant")).expect("usable");
        assert_eq!(
            found,
            Security::Enclave {
                name: "/uav1/plant".into(),
                dir: root.join("enclaves/uav1/plant"),
                strategy: Strategy::Enforce
            }
        );
        // The override wins over the argument.
        let mut overridden = env("true", "Enforce", Some(&root));
        overridden.enclave_override = Some("/uav1/plant".into());
        assert!(matches!(
            resolve(&overridden, Some("/other")),
            Ok(Security::Enclave { .. })
        ));
        // Without either, the root enclave `/`: KEYSTORE/enclaves itself.
        let error = resolve(&env("true", "Enforce", Some(&root)), None).expect_err("no files at the root");
        assert!(
            matches!(error, SecurityError::MissingFile { ref enclave, .. } if enclave == "/"),
            "{error}"
        );
        let _ = std::fs::remove_dir_all(root);
    }

    #[test]
    fn security_refuses_enclave_names_that_leave_the_keystore() {
        for name in ["plant", "/../etc", "/a//b", "/a/b/", "/a b", "/a/./b"] {
            let got = resolve(&env("true", "Permissive", Some(Path::new("/tmp/ks"))), Some(name));
            assert_eq!(got, Err(SecurityError::BadEnclaveName(name.into())), "{name}");
        }
    }
}
