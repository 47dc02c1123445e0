//! CDR as ROS 2 puts it on the wire and into recordings: a 4-byte
//! encapsulation header (`00 01 00 00`: plain CDR, little endian), then the
//! message.

use byteorder::{BigEndian, LittleEndian};
use serde::de::DeserializeOwned;
use serde::Serialize;

/// The encapsulation header of little-endian plain CDR.
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];
/// The encapsulation header of big-endian plain CDR.
pub const CDR_BE_HEADER: [u8; 4] = [0x00, 0x00, 0x00, 0x00];

/// Why bytes are not a message.
#[derive(Debug, thiserror::Error)]
pub enum CdrError {
    /// Shorter than the encapsulation header.
    #[error("{0} bytes: shorter than the 4-byte CDR encapsulation header")]
    TooShort(usize),
    /// An encapsulation other than plain CDR.
    #[error("encapsulation {0:02x?}: not plain CDR (00 00 or 00 01)")]
    Encapsulation([u8; 2]),
    /// The CDR does not decode as the type.
    #[error("{0}")]
    Decode(String),
    /// The message does not encode (a value CDR cannot carry).
    #[error("{0}")]
    Encode(String),
}

/// The little-endian CDR of `message`, header included.
///
/// # Errors
/// A value CDR cannot carry (none of this project's messages has one).
pub fn encode<M: Serialize>(message: &M) -> Result<Vec<u8>, CdrError> {
    let body = cdr_encoding::to_vec::<M, LittleEndian>(message).map_err(|e| CdrError::Encode(e.to_string()))?;
    let mut bytes = Vec::with_capacity(body.len() + 4);
    bytes.extend_from_slice(&CDR_LE_HEADER);
    bytes.extend_from_slice(&body);
    Ok(bytes)
}

/// The message in `bytes` (plain CDR of either byte order, header included).
///
/// # Errors
/// A missing or unknown header, or bytes that are not the type.
pub fn decode<M: DeserializeOwned>(bytes: &[u8]) -> Result<M, CdrError> {
    let (header, body) = bytes.split_at_checked(4).ok_or(CdrError::TooShort(bytes.len()))?;
    let decoded = match [header[0], header[1]] {
        [0x00, 0x01] => cdr_encoding::from_bytes::<M, LittleEndian>(body),
        [0x00, 0x00] => cdr_encoding::from_bytes::<M, BigEndian>(body),
        other => return Err(CdrError::Encapsulation(other)),
    };
    decoded.map(|(m, _)| m).map_err(|e| CdrError::Decode(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use quad_msgs::{Header, StringMessage, Time, TrajectoryReference};

    #[test]
    fn a_message_round_trips_and_its_bytes_are_the_wire_layout() {
        let message = StringMessage { data: "BLUE".into() };
        let bytes = encode(&message).expect("encodes");
        // Header, then the string: length 5 (with the NUL), the bytes, the NUL.
        assert_eq!(bytes, [0, 1, 0, 0, 5, 0, 0, 0, b'B', b'L', b'U', b'E', 0]);
        assert_eq!(decode::<StringMessage>(&bytes).expect("decodes"), message);
        let reference = TrajectoryReference {
            header: Header::new(Time { sec: 3, nanosec: 7 }, "odom"),
            ..TrajectoryReference::default()
        };
        assert_eq!(
            decode::<TrajectoryReference>(&encode(&reference).expect("encodes")).expect("decodes"),
            reference
        );
    }

    #[test]
    fn bytes_that_are_not_a_message_are_refused_with_the_reason() {
        assert!(matches!(decode::<StringMessage>(&[0, 1]), Err(CdrError::TooShort(2))));
        assert!(matches!(
            decode::<StringMessage>(&[0, 7, 0, 0, 1, 0, 0, 0, 0]),
            Err(CdrError::Encapsulation([0, 7]))
        ));
        // A string claiming 1,000 bytes in a 4-byte body.
        assert!(matches!(
            decode::<StringMessage>(&[0, 1, 0, 0, 0xe8, 3, 0, 0, b'a']),
            Err(CdrError::Decode(_))
        ));
    }
}
