//! The one codec of the protocol (DESIGN.md invariant 5): a fixed header, then a bincode 2
//! body with fixed-width little-endian integers and a size limit. Decoding is total: any byte
//! string yields either a message or a typed [`CodecError`], never a panic.

use bincode::config::{Configuration, Fixint, Limit, LittleEndian};
use serde::{de::DeserializeOwned, Deserialize, Serialize};
use thiserror::Error;

/// Frame magic: "MMAS".
pub const MAGIC: [u8; 4] = *b"MMAS";
/// Bumped on any incompatible change of a message or the header.
pub const PROTOCOL_VERSION: u16 = 7;
/// Largest frame accepted (header + body), in bytes.
pub const MAX_FRAME: usize = 1 << 20;

type Cfg = Configuration<LittleEndian, Fixint, Limit<MAX_FRAME>>;

fn cfg() -> Cfg {
    bincode::config::standard()
        .with_little_endian()
        .with_fixed_int_encoding()
        .with_limit::<MAX_FRAME>()
}

/// The header every frame starts with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Header {
    pub magic: [u8; 4],
    pub version: u16,
    pub run_id: u64,
    pub sender: u32,
    pub kind: u16,
    pub mission: u64,
    pub step: u32,
}

/// Encoded size of [`Header`]: 4 + 2 + 8 + 4 + 2 + 8 + 4.
pub const HEADER_LEN: usize = 32;
/// The room [`encode`] starts a frame with: an observation or an action fits, a larger frame
/// (a report with prediction, a demonstration, a tuple set) grows it.
const FRAME_CAPACITY: usize = 512;

impl Header {
    pub fn new(run_id: u64, sender: u32, kind: u16, mission: u64, step: u32) -> Self {
        Header {
            magic: MAGIC,
            version: PROTOCOL_VERSION,
            run_id,
            sender,
            kind,
            mission,
            step,
        }
    }
}

/// Why a frame was refused.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum CodecError {
    #[error("frame of {0} bytes is shorter than the header")]
    Short(usize),
    #[error("frame of {0} bytes exceeds the limit of {MAX_FRAME}")]
    TooLarge(usize),
    #[error("wrong magic {0:02x?}")]
    Magic([u8; 4]),
    #[error("protocol version {0}, expected {PROTOCOL_VERSION}")]
    Version(u16),
    #[error("body does not decode: {0}")]
    Body(String),
    #[error("unknown message kind {0}")]
    Kind(u16),
    #[error("{0} trailing bytes after the body")]
    Trailing(usize),
    #[error("encoding failed: {0}")]
    Encode(String),
}

impl CodecError {
    /// A short name for per-service rejection counters (`sim/agent/0/act: magic`).
    pub fn reason(&self) -> &'static str {
        match self {
            CodecError::Short(_) => "short",
            CodecError::TooLarge(_) => "too_large",
            CodecError::Magic(_) => "magic",
            CodecError::Version(_) => "version",
            CodecError::Body(_) => "body",
            CodecError::Kind(_) => "kind",
            CodecError::Trailing(_) => "trailing",
            CodecError::Encode(_) => "encode",
        }
    }
}

/// Encode `body` behind `header`.
pub fn encode<T: Serialize>(header: &Header, body: &T) -> Result<Vec<u8>, CodecError> {
    // one buffer, sized for the frames a step sends: two grown from empty (bincode's
    // encode_to_vec) cost several reallocations and a copy, every frame
    let mut out = Vec::with_capacity(FRAME_CAPACITY);
    let e = |e: bincode::error::EncodeError| CodecError::Encode(e.to_string());
    bincode::serde::encode_into_std_write(header, &mut out, cfg()).map_err(e)?;
    debug_assert_eq!(out.len(), HEADER_LEN);
    bincode::serde::encode_into_std_write(body, &mut out, cfg()).map_err(e)?;
    if out.len() > MAX_FRAME {
        return Err(CodecError::TooLarge(out.len()));
    }
    Ok(out)
}

/// Decode only the header (to route or reject a frame before decoding its body).
pub fn decode_header(bytes: &[u8]) -> Result<Header, CodecError> {
    if bytes.len() < HEADER_LEN {
        return Err(CodecError::Short(bytes.len()));
    }
    if bytes.len() > MAX_FRAME {
        return Err(CodecError::TooLarge(bytes.len()));
    }
    let (h, _): (Header, usize) = bincode::serde::decode_from_slice(&bytes[..HEADER_LEN], cfg())
        .map_err(|e| CodecError::Body(e.to_string()))?;
    if h.magic != MAGIC {
        return Err(CodecError::Magic(h.magic));
    }
    if h.version != PROTOCOL_VERSION {
        return Err(CodecError::Version(h.version));
    }
    Ok(h)
}

/// Decode a whole frame; the body must use every remaining byte.
pub fn decode<T: DeserializeOwned>(bytes: &[u8]) -> Result<(Header, T), CodecError> {
    let h = decode_header(bytes)?;
    let rest = &bytes[HEADER_LEN..];
    let (body, used): (T, usize) = bincode::serde::decode_from_slice(rest, cfg())
        .map_err(|e| CodecError::Body(e.to_string()))?;
    if used != rest.len() {
        return Err(CodecError::Trailing(rest.len() - used));
    }
    Ok((h, body))
}

/// Sealed-file magic: "MMCK".
pub const FILE_MAGIC: [u8; 4] = *b"MMCK";
/// Bytes before a sealed file's payload: magic, tag, version (u16), payload length (u64),
/// SHA-256 of the payload.
pub const FILE_HEADER_LEN: usize = 4 + 4 + 2 + 8 + 32;
/// Largest sealed payload accepted (opponent data of long recordings is tens of MiB).
pub const MAX_FILE: usize = 1 << 30;

type FileCfg = Configuration<LittleEndian, Fixint, Limit<MAX_FILE>>;

fn file_cfg() -> FileCfg {
    bincode::config::standard()
        .with_little_endian()
        .with_fixed_int_encoding()
        .with_limit::<MAX_FILE>()
}

/// Why a sealed file was refused: each names what is wrong, so a caller can say
/// "`path`: truncated" or "`path`: not a predator checkpoint".
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum FileError {
    #[error("truncated ({have} bytes, expected {want})")]
    Truncated { have: usize, want: usize },
    #[error("not a MeMAS-P file (magic {0:02x?})")]
    Magic([u8; 4]),
    #[error("a {found} file, expected a {want} file")]
    Tag { found: String, want: String },
    #[error("format version {found}, this build reads version {want}")]
    Version { found: u16, want: u16 },
    #[error("checksum mismatch: the file is corrupt")]
    Checksum,
    #[error("{0} trailing bytes after the payload")]
    Trailing(usize),
    #[error("payload does not decode: {0}")]
    Body(String),
    #[error("encoding failed: {0}")]
    Encode(String),
}

fn checksum(bytes: &[u8]) -> [u8; 32] {
    use sha2::{Digest, Sha256};
    Sha256::digest(bytes).into()
}

/// Seal `body` as a versioned file of kind `tag` (checkpoints, opponent data): a header with
/// the payload's length and SHA-256, then the bincode payload. Write it with
/// [`crate::files::write_atomic`].
pub fn seal<T: Serialize>(tag: [u8; 4], version: u16, body: &T) -> Result<Vec<u8>, FileError> {
    let payload = bincode::serde::encode_to_vec(body, file_cfg())
        .map_err(|e| FileError::Encode(e.to_string()))?;
    let mut out = Vec::with_capacity(FILE_HEADER_LEN + payload.len());
    out.extend_from_slice(&FILE_MAGIC);
    out.extend_from_slice(&tag);
    out.extend_from_slice(&version.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&checksum(&payload));
    out.extend_from_slice(&payload);
    Ok(out)
}

/// Open a sealed file of kind `tag` and `version`; total: any byte string gives the body or a
/// [`FileError`].
pub fn unseal<T: DeserializeOwned>(
    tag: [u8; 4],
    version: u16,
    bytes: &[u8],
) -> Result<T, FileError> {
    // what the file is comes first (a text file is "not a MeMAS-P file", not "truncated"),
    // then which kind, then whether it is whole
    let head = |from: usize| {
        let mut b = [0u8; 4];
        let have = bytes.get(from..).unwrap_or(&[]);
        let n = have.len().min(4);
        b[..n].copy_from_slice(&have[..n]);
        (b, n)
    };
    let (magic, n) = head(0);
    if n > 0 && magic[..n] != FILE_MAGIC[..n] {
        return Err(FileError::Magic(magic));
    }
    let (found, n) = head(4);
    if n == 4 && found != tag {
        return Err(FileError::Tag {
            found: String::from_utf8_lossy(&found).into_owned(),
            want: String::from_utf8_lossy(&tag).into_owned(),
        });
    }
    if bytes.len() < FILE_HEADER_LEN {
        return Err(FileError::Truncated {
            have: bytes.len(),
            want: FILE_HEADER_LEN,
        });
    }
    let v = u16::from_le_bytes(bytes[8..10].try_into().expect("2 bytes"));
    if v != version {
        return Err(FileError::Version {
            found: v,
            want: version,
        });
    }
    let len = u64::from_le_bytes(bytes[10..18].try_into().expect("8 bytes"));
    let payload = &bytes[FILE_HEADER_LEN..];
    let want = FILE_HEADER_LEN as u64 + len;
    if (bytes.len() as u64) < want {
        return Err(FileError::Truncated {
            have: bytes.len(),
            want: want.min(usize::MAX as u64) as usize,
        });
    }
    if payload.len() as u64 > len {
        return Err(FileError::Trailing(payload.len() - len as usize));
    }
    if checksum(payload) != bytes[18..50] {
        return Err(FileError::Checksum);
    }
    let (body, used): (T, usize) = bincode::serde::decode_from_slice(payload, file_cfg())
        .map_err(|e| FileError::Body(e.to_string()))?;
    if used != payload.len() {
        return Err(FileError::Trailing(payload.len() - used));
    }
    Ok(body)
}

/// Open a file of sealed records written one after another (a log that grows by one sealed
/// record at a time): every record, in order, or the first one's [`FileError`]; total.
pub fn unseal_each<T: DeserializeOwned>(
    tag: [u8; 4],
    version: u16,
    mut bytes: &[u8],
) -> Result<Vec<T>, FileError> {
    let mut out = Vec::new();
    while !bytes.is_empty() {
        // a record's length from its header; unseal says what is wrong with a short one
        let len = bytes
            .get(10..18)
            .map_or(0, |b| u64::from_le_bytes(b.try_into().expect("8 bytes")));
        let end = (FILE_HEADER_LEN as u64)
            .saturating_add(len)
            .min(bytes.len() as u64) as usize;
        out.push(unseal(tag, version, &bytes[..end])?);
        bytes = &bytes[end..];
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct Probe {
        a: u8,
        v: Vec<f64>,
    }

    #[test]
    fn records_sealed_one_after_another_open_in_order_and_a_cut_one_is_refused() {
        let a = Probe { a: 1, v: vec![0.5] };
        let b = Probe { a: 2, v: vec![] };
        let mut log = seal(*b"TEST", 1, &a).unwrap();
        log.extend(seal(*b"TEST", 1, &b).unwrap());
        assert_eq!(unseal_each::<Probe>(*b"TEST", 1, &log).unwrap(), vec![a, b]);
        assert_eq!(unseal_each::<Probe>(*b"TEST", 1, &[]).unwrap(), vec![]);
        for cut in [1, 5, FILE_HEADER_LEN + 3] {
            let e = unseal_each::<Probe>(*b"TEST", 1, &log[..log.len() - cut]).unwrap_err();
            assert!(matches!(e, FileError::Truncated { .. }), "{cut}: {e}");
        }
        let e = unseal_each::<Probe>(*b"TEST", 2, &log).unwrap_err();
        assert!(matches!(e, FileError::Version { .. }), "{e}");
    }

    #[test]
    fn round_trip_and_header_size() {
        let h = Header::new(42, 3, 7, 9, 11);
        let p = Probe {
            a: 5,
            v: vec![0.5, 1.0],
        };
        let f = encode(&h, &p).unwrap();
        let (h2, p2): (Header, Probe) = decode(&f).unwrap();
        assert_eq!((h, p), (h2, p2));
    }

    #[test]
    fn rejects_wrong_magic_version_trailing_and_short() {
        let h = Header::new(1, 0, 0, 0, 0);
        let mut f = encode(&h, &Probe { a: 1, v: vec![] }).unwrap();
        assert_eq!(decode::<Probe>(&f[..10]), Err(CodecError::Short(10)));
        let mut g = f.clone();
        g.push(0);
        assert_eq!(decode::<Probe>(&g), Err(CodecError::Trailing(1)));
        f[4] = 99;
        assert!(matches!(decode::<Probe>(&f), Err(CodecError::Version(_))));
        f[0] = b'X';
        assert!(matches!(decode::<Probe>(&f), Err(CodecError::Magic(_))));
    }

    #[test]
    fn a_huge_length_prefix_is_an_error_not_an_allocation() {
        let h = Header::new(1, 0, 0, 0, 0);
        let mut f = encode(&h, &Probe { a: 1, v: vec![] }).unwrap();
        // the Vec length (u64 LE) follows the u8 field
        let at = HEADER_LEN + 1;
        f[at..at + 8].copy_from_slice(&u64::MAX.to_le_bytes());
        assert!(matches!(decode::<Probe>(&f), Err(CodecError::Body(_))));
    }

    #[test]
    fn sealed_files_refuse_truncation_corruption_and_foreign_files() {
        let p = Probe {
            a: 3,
            v: vec![0.25; 10],
        };
        let f = seal(*b"TEST", 2, &p).unwrap();
        assert_eq!(unseal::<Probe>(*b"TEST", 2, &f).unwrap(), p);
        assert!(matches!(
            unseal::<Probe>(*b"TEST", 2, &f[..f.len() - 1]),
            Err(FileError::Truncated { .. })
        ));
        assert!(matches!(
            unseal::<Probe>(*b"TEST", 2, &f[..20]),
            Err(FileError::Truncated { .. })
        ));
        let mut g = f.clone();
        *g.last_mut().unwrap() ^= 1;
        assert_eq!(unseal::<Probe>(*b"TEST", 2, &g), Err(FileError::Checksum));
        assert!(matches!(
            unseal::<Probe>(*b"OTHR", 2, &f),
            Err(FileError::Tag { .. })
        ));
        assert!(matches!(
            unseal::<Probe>(*b"TEST", 3, &f),
            Err(FileError::Version { found: 2, want: 3 })
        ));
        assert!(matches!(
            unseal::<Probe>(
                *b"TEST",
                2,
                b"hello world, this is not a sealed file at all......"
            ),
            Err(FileError::Magic(_))
        ));
        // a short file is named for what it is before it is called truncated
        assert!(matches!(
            unseal::<Probe>(*b"TEST", 2, b"[field]\nsize = 3\n"),
            Err(FileError::Magic(_))
        ));
        assert!(matches!(
            unseal::<Probe>(*b"OTHR", 2, &f[..12]),
            Err(FileError::Tag { .. })
        ));
        assert!(matches!(
            unseal::<Probe>(*b"TEST", 2, &f[..3]),
            Err(FileError::Truncated { .. })
        ));
        assert!(matches!(
            unseal::<Probe>(*b"TEST", 2, b""),
            Err(FileError::Truncated { .. })
        ));
    }
}
