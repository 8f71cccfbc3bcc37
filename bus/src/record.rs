//! Message logs (`memas launch --record`, `memas replay`): every frame one node publishes, in
//! the order it published them, behind a self-describing header.
//!
//! Layout of a log file:
//! ```text
//! "MEMASLOG"                       8 bytes of magic
//! u32 LE                           length of the header text
//! header text                      TOML: format, protocol version, run id, node, frame layout
//! records, each:
//!   u32 LE  n                      bytes that follow in this record (5 + frame length)
//!   u8      topic variant          Topic::code
//!   u32 LE  topic index
//!   frame                          the protocol frame exactly as published
//! ```
//! A [`LogWriter`] flushes whenever the mission of the frames changes, so a process killed
//! mid-run leaves every finished mission readable; [`read_log`] recovers the longest whole
//! prefix of records and says how many bytes it dropped.

use std::io::{BufWriter, Write};
use std::path::Path;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::codec::{decode_header, PROTOCOL_VERSION};
use crate::topic::Topic;
use crate::transport::{Node, Outbox};

/// Log-file magic.
pub const LOG_MAGIC: [u8; 8] = *b"MEMASLOG";
/// Bumped on any incompatible change of the layout above.
pub const LOG_FORMAT: u16 = 1;
/// Bytes of a record before its frame: topic variant (1) + topic index (4).
const RECORD_TOPIC_LEN: usize = 5;
/// Largest header text accepted.
const MAX_HEADER_TEXT: usize = 1 << 16;

/// The self-describing header of a log.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct LogHeader {
    pub format: u16,
    pub protocol: u16,
    /// The run id, hex, as in the iceoryx2 prefix.
    pub run_id: String,
    /// The node whose published frames follow, e.g. `navigator-2`.
    pub node: String,
    pub layout: String,
}

impl LogHeader {
    pub fn new(run_id: &str, node: &str) -> LogHeader {
        LogHeader {
            format: LOG_FORMAT,
            protocol: PROTOCOL_VERSION,
            run_id: run_id.into(),
            node: node.into(),
            layout: "records of: u32 LE length n, u8 topic variant, u32 LE topic index, \
                     n - 5 bytes of protocol frame"
                .into(),
        }
    }
}

/// Where a recording node puts the frames it publishes.
pub trait FrameSink {
    fn record(&mut self, topic: Topic, frame: &[u8]) -> std::io::Result<()>;
}

/// Frames kept in memory (a replay's side of the comparison).
impl FrameSink for Vec<(Topic, Vec<u8>)> {
    fn record(&mut self, topic: Topic, frame: &[u8]) -> std::io::Result<()> {
        self.push((topic, frame.to_vec()));
        Ok(())
    }
}

/// Writes a log file, flushed at every change of mission and when dropped. Its errors name
/// the file (a full disk: "record/navigator-0.log: No space left on device").
pub struct LogWriter {
    out: BufWriter<std::fs::File>,
    mission: Option<u64>,
    path: std::path::PathBuf,
}

impl LogWriter {
    /// Create (truncate) the log at `path` and write its header.
    pub fn create(path: &Path, header: &LogHeader) -> std::io::Result<LogWriter> {
        let text = toml::to_string(header).map_err(std::io::Error::other)?;
        let mut out = BufWriter::with_capacity(1 << 16, std::fs::File::create(path)?);
        out.write_all(&LOG_MAGIC)?;
        out.write_all(&(text.len() as u32).to_le_bytes())?;
        out.write_all(text.as_bytes())?;
        out.flush()?;
        Ok(LogWriter {
            out,
            mission: None,
            path: path.to_path_buf(),
        })
    }

    fn write(&mut self, topic: Topic, frame: &[u8]) -> std::io::Result<()> {
        // every frame the nodes publish has a valid header; the mission of one that does not
        // (a test's garbage) leaves the flush point where it was
        if let Ok(h) = decode_header(frame) {
            if self.mission.is_some_and(|m| m != h.mission) {
                self.out.flush()?;
            }
            self.mission = Some(h.mission);
        }
        let (variant, index) = topic.code();
        let n = (RECORD_TOPIC_LEN + frame.len()) as u32;
        self.out.write_all(&n.to_le_bytes())?;
        self.out.write_all(&[variant])?;
        self.out.write_all(&index.to_le_bytes())?;
        self.out.write_all(frame)
    }
}

impl FrameSink for LogWriter {
    fn record(&mut self, topic: Topic, frame: &[u8]) -> std::io::Result<()> {
        self.write(topic, frame)
            .map_err(|e| std::io::Error::new(e.kind(), format!("{}: {e}", self.path.display())))
    }
}

impl Drop for LogWriter {
    fn drop(&mut self) {
        let _ = self.out.flush();
    }
}

/// Why a log cannot be read at all (a damaged tail is recovered instead, see [`Log`]).
#[derive(Debug, Error, PartialEq, Eq)]
pub enum LogError {
    #[error("not a MeMAS-P message log (wrong magic)")]
    Magic,
    #[error("log header is cut short")]
    ShortHeader,
    #[error("log header does not parse: {0}")]
    Header(String),
    #[error("log format {0}, this build reads {LOG_FORMAT}")]
    Format(u16),
}

/// A log as read back: its header, the whole records, and what was dropped at the end.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Log {
    pub header: LogHeader,
    pub frames: Vec<(Topic, Vec<u8>)>,
    /// Bytes after the last whole record (a cut or damaged tail), dropped.
    pub dropped_bytes: usize,
    /// Why the tail was dropped, when it was.
    pub tail: Option<String>,
}

/// Read a log, recovering the longest prefix of whole records.
pub fn read_log(bytes: &[u8]) -> Result<Log, LogError> {
    if bytes.len() < LOG_MAGIC.len() || bytes[..LOG_MAGIC.len()] != LOG_MAGIC {
        return Err(if bytes.len() < LOG_MAGIC.len() {
            LogError::ShortHeader
        } else {
            LogError::Magic
        });
    }
    let mut at = LOG_MAGIC.len();
    let text_len = read_u32(bytes, at).ok_or(LogError::ShortHeader)? as usize;
    at += 4;
    if text_len > MAX_HEADER_TEXT || bytes.len() < at + text_len {
        return Err(LogError::ShortHeader);
    }
    let text = std::str::from_utf8(&bytes[at..at + text_len])
        .map_err(|e| LogError::Header(e.to_string()))?;
    let header: LogHeader = toml::from_str(text).map_err(|e| LogError::Header(e.to_string()))?;
    if header.format != LOG_FORMAT {
        return Err(LogError::Format(header.format));
    }
    at += text_len;
    let mut frames = Vec::new();
    let mut tail = None;
    while at < bytes.len() {
        let Some(n) = read_u32(bytes, at).map(|n| n as usize) else {
            tail = Some("a record length is cut short".to_string());
            break;
        };
        if !(RECORD_TOPIC_LEN..=RECORD_TOPIC_LEN + crate::codec::MAX_FRAME).contains(&n) {
            tail = Some(format!("record at byte {at} has an impossible length {n}"));
            break;
        }
        if bytes.len() < at + 4 + n {
            tail = Some(format!(
                "record at byte {at} needs {n} bytes, {} are left",
                bytes.len() - at - 4
            ));
            break;
        }
        let rec = &bytes[at + 4..at + 4 + n];
        let index = u32::from_le_bytes(rec[1..5].try_into().expect("4 bytes"));
        let Some(topic) = Topic::from_code(rec[0], index) else {
            tail = Some(format!(
                "record at byte {at} names no service ({}, {index})",
                rec[0]
            ));
            break;
        };
        frames.push((topic, rec[RECORD_TOPIC_LEN..].to_vec()));
        at += 4 + n;
    }
    Ok(Log {
        header,
        frames,
        dropped_bytes: bytes.len() - at,
        tail,
    })
}

fn read_u32(bytes: &[u8], at: usize) -> Option<u32> {
    let b = bytes.get(at..at + 4)?;
    Some(u32::from_le_bytes(b.try_into().expect("4 bytes")))
}

/// A node whose published frames are also given to a [`FrameSink`], in order. The wrapped
/// node does not know; status frames (for inspectors, timed by the transport) are not
/// recorded. A failing sink stops the node at its next idle tick with the error.
pub struct Recorded<'a> {
    pub inner: &'a mut dyn Node,
    pub sink: &'a mut dyn FrameSink,
    error: Option<String>,
}

impl<'a> Recorded<'a> {
    pub fn new(inner: &'a mut dyn Node, sink: &'a mut dyn FrameSink) -> Recorded<'a> {
        Recorded {
            inner,
            sink,
            error: None,
        }
    }

    fn record_from(&mut self, out: &Outbox, from: usize) {
        for (t, f) in &out.frames()[from..] {
            if let Err(e) = self.sink.record(*t, f) {
                self.error
                    .get_or_insert_with(|| format!("message log: {e}"));
            }
        }
    }
}

impl Node for Recorded<'_> {
    fn label(&self) -> String {
        self.inner.label()
    }
    fn subscriptions(&self) -> Vec<Topic> {
        self.inner.subscriptions()
    }
    fn publications(&self) -> Vec<Topic> {
        self.inner.publications()
    }
    fn start(&mut self, out: &mut Outbox) {
        let from = out.frames().len();
        self.inner.start(out);
        self.record_from(out, from);
    }
    fn on_frame(&mut self, topic: Topic, frame: &[u8], out: &mut Outbox) {
        let from = out.frames().len();
        self.inner.on_frame(topic, frame, out);
        self.record_from(out, from);
    }
    fn reject_frame(&mut self, topic: Topic, reason: &'static str) {
        self.inner.reject_frame(topic, reason);
    }
    fn on_idle(&mut self, idle: std::time::Duration, out: &mut Outbox) -> Result<(), String> {
        if let Some(e) = &self.error {
            return Err(e.clone());
        }
        let from = out.frames().len();
        let r = self.inner.on_idle(idle, out);
        self.record_from(out, from);
        r
    }
    fn status(&self) -> Option<(Topic, Vec<u8>)> {
        self.inner.status()
    }
    fn done(&self) -> bool {
        self.inner.done()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codec::{encode, Header};
    use crate::messages::{Act, Kind};

    fn frame(mission: u64, step: u32, action: u8) -> Vec<u8> {
        encode(
            &Header::new(7, 1, Kind::Act as u16, mission, step),
            &Act { action },
        )
        .unwrap()
    }

    fn written(frames: &[(Topic, Vec<u8>)]) -> Vec<u8> {
        // one folder per call: the tests run in parallel, and each removes its folder
        static CALLS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let k = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("memas-log-{}-{k}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("test.log");
        {
            let mut w = LogWriter::create(&p, &LogHeader::new("7", "navigator-1")).unwrap();
            for (t, f) in frames {
                w.record(*t, f).unwrap();
            }
        }
        let b = std::fs::read(&p).unwrap();
        let _ = std::fs::remove_dir_all(&dir);
        b
    }

    #[test]
    fn a_log_reads_back_every_frame_in_order() {
        let frames: Vec<_> = (0..20)
            .map(|k| (Topic::Act(1), frame(k / 5, (k % 5) as u32, k as u8 % 5)))
            .chain([(Topic::Reports, frame(9, 0, 0))])
            .collect();
        let log = read_log(&written(&frames)).unwrap();
        assert_eq!(log.header, LogHeader::new("7", "navigator-1"));
        assert_eq!(log.frames, frames);
        assert_eq!((log.dropped_bytes, log.tail), (0, None));
    }

    #[test]
    fn a_cut_log_keeps_its_whole_records_and_counts_the_rest() {
        let frames: Vec<_> = (0..10).map(|k| (Topic::Act(1), frame(k, 0, 1))).collect();
        let b = written(&frames);
        let record = 4 + RECORD_TOPIC_LEN + frames[0].1.len();
        for cut in [1, 3, record - 1, record + 2] {
            let log = read_log(&b[..b.len() - cut]).unwrap();
            let whole = 10 - cut.div_ceil(record);
            assert_eq!(log.frames[..], frames[..whole], "cut {cut}");
            assert_eq!(log.dropped_bytes, (10 - whole) * record - cut, "cut {cut}");
            assert!(log.tail.is_some());
        }
    }

    #[test]
    fn a_record_naming_no_service_ends_the_readable_prefix() {
        let frames: Vec<_> = (0..4).map(|k| (Topic::Act(1), frame(k, 0, 1))).collect();
        let mut b = written(&frames);
        let record = 4 + RECORD_TOPIC_LEN + frames[0].1.len();
        let third = b.len() - 2 * record;
        b[third + 4] = 200;
        let log = read_log(&b).unwrap();
        assert_eq!(log.frames.len(), 2);
        assert_eq!(log.dropped_bytes, 2 * record);
    }

    #[test]
    fn a_foreign_file_is_refused() {
        assert_eq!(read_log(b"MMCKxxxxxxxx"), Err(LogError::Magic));
        assert_eq!(read_log(b"MEMAS"), Err(LogError::ShortHeader));
        let mut b = written(&[]);
        b.truncate(14);
        assert_eq!(read_log(&b), Err(LogError::ShortHeader));
    }
}
