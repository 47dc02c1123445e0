//! Why an incoming message (or a limit) was refused: [`InputError`], returned
//! by the conversions ([`crate::convert`]), the stamps ([`crate::Time`]) and the
//! tf2 names ([`crate::tf`]). A leaf: it uses no other module of the crate.

/// Why an incoming message (or a limit) was refused: the field and the reason.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InputError {
    /// A NaN or infinity.
    #[error("`{field}` is not finite")]
    NonFinite {
        /// The message field, e.g. `pose.pose.position`.
        field: &'static str,
    },
    /// A vector's magnitude (or a scalar's absolute value) above its limit.
    #[error("`{field}` has magnitude {magnitude}, above the limit {limit}")]
    TooLarge {
        /// The message field.
        field: &'static str,
        /// Euclidean norm, or absolute value of a scalar.
        magnitude: f64,
        /// The largest accepted magnitude.
        limit: f64,
    },
    /// A scalar outside its allowed interval.
    #[error("`{field}` = {value} is outside [{min}, {max}]")]
    OutOfRange {
        /// The message field, e.g. `rotor_thrusts_n[2]`.
        field: &'static str,
        /// The value received.
        value: f64,
        /// Smallest allowed value.
        min: f64,
        /// Largest allowed value.
        max: f64,
    },
    /// An orientation quaternion too far from unit norm to be trusted.
    #[error("`{field}` has norm {norm}, not 1 within {tolerance}")]
    NotUnitQuaternion {
        /// The message field.
        field: &'static str,
        /// Its norm.
        norm: f64,
        /// The accepted deviation of the norm from 1.
        tolerance: f64,
    },
    /// A frame id that is not the expected frame (see the module docs).
    #[error("`{field}` is `{found}`, expected `{expected}` or a name ending in `/{expected}`")]
    WrongFrame {
        /// `header.frame_id` or `child_frame_id`.
        field: &'static str,
        /// The frame id received.
        found: String,
        /// The expected frame.
        expected: &'static str,
    },
    /// A time in seconds that is negative, non-finite or beyond `i32::MAX` s.
    #[error("time {seconds} s is not in [0, 2^31) s")]
    InvalidTime {
        /// The value given.
        seconds: f64,
    },
    /// A stamp with a negative `sec` or with `nanosec` of a second or more.
    #[error("stamp (sec {sec}, nanosec {nanosec}) is malformed: need sec >= 0 and nanosec < 1e9")]
    InvalidStamp {
        /// Seconds received.
        sec: i32,
        /// Nanoseconds received.
        nanosec: u32,
    },
    /// A limit (configuration) that is not a positive finite number.
    #[error("limit `{name}` = {value} must be positive and finite")]
    InvalidLimit {
        /// The limit's name.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// A name (a configured frame prefix) that is not a valid tf2 name.
    #[error("`{field}` = `{found}` is not valid: {why}")]
    InvalidName {
        /// The parameter or field.
        field: &'static str,
        /// What was given (its first 64 characters).
        found: String,
        /// What a valid one looks like.
        why: &'static str,
    },
}
