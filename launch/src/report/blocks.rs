//! Per-block outcome shares of a run, and `blocks.csv`: written whole at the end, and grown
//! block by block while the run goes (issue 13), so a plot or a notebook can follow a run and a
//! stopped run keeps the blocks it did.

use std::io::Write;
use std::path::{Path, PathBuf};

pub use memas_world::mission::BLOCK;
use memas_world::mission::{outcome_shares, NavigatorResult};

use crate::Failure;

/// Per-block percentages of each outcome, over the navigators, in blocks of `size` missions
/// (the scenario's `block`; [`BLOCK`] the paper's): (missions at the block's end, shares); a
/// last, shorter block too.
pub fn blocks(results: &[Vec<NavigatorResult>], size: u64) -> Vec<(usize, [f64; 5])> {
    let size = size.max(1) as usize;
    results
        .chunks(size)
        .enumerate()
        .map(|(b, c)| (b * size + c.len(), outcome_shares(c)))
        .collect()
}

pub const HEADER: &str = "seed,block_end,success,collision,captured,mine,timeout\n";

/// One line of `blocks.csv`.
pub fn line(seed: u64, end: usize, v: &[f64; 5]) -> String {
    format!(
        "{seed},{end},{:.4},{:.4},{:.4},{:.4},{:.4}\n",
        v[0], v[1], v[2], v[3], v[4]
    )
}

/// `blocks.csv` of a running run, a line appended (and flushed) at each block's end.
pub struct LiveCsv {
    path: PathBuf,
    seed: u64,
    /// The file and the last block end written: a run restarted from a checkpoint sends the
    /// blocks after it again, which are not written twice.
    file: std::sync::Mutex<(std::fs::File, u64)>,
}

impl LiveCsv {
    /// Start `dir/blocks.csv`; a resumed run keeps the lines of the blocks up to the mission
    /// it resumes from (`keep_to`), the rest it will write again.
    pub fn start(dir: &Path, seed: u64, keep_to: Option<u64>) -> Result<LiveCsv, Failure> {
        let path = dir.join("blocks.csv");
        let io = |e: std::io::Error| Failure::Io(format!("{}: {e}", path.display()));
        let mut text = String::from(HEADER);
        if let Some(m) = keep_to {
            let old = std::fs::read_to_string(&path).unwrap_or_default();
            for l in old.lines().skip(1) {
                let end = l.split(',').nth(1).and_then(|e| e.parse::<u64>().ok());
                if end.is_some_and(|e| e <= m) {
                    text.push_str(l);
                    text.push('\n');
                }
            }
        }
        crate::files::write_atomic(&path, text.as_bytes()).map_err(io)?;
        let file = std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .map_err(io)?;
        Ok(LiveCsv {
            path,
            seed,
            file: std::sync::Mutex::new((file, keep_to.unwrap_or(0))),
        })
    }

    /// Append the block that ended at mission `end`; a failed write is said once, not fatal
    /// (the whole file is written again at the end).
    pub fn append(&self, end: u64, v: &[f64; 5]) {
        let mut g = self.file.lock().unwrap_or_else(|e| e.into_inner());
        let (f, last) = &mut *g;
        if end <= *last {
            return;
        }
        *last = end;
        if let Err(e) = f
            .write_all(line(self.seed, end as usize, v).as_bytes())
            .and_then(|_| f.flush())
        {
            tracing::warn!("{}: {e}", self.path.display());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_resumed_csv_keeps_the_blocks_up_to_its_checkpoint() {
        let d = std::env::temp_dir().join(format!("memas-blocks-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let c = LiveCsv::start(&d, 4, None).unwrap();
        for end in [100, 200, 300, 200, 300] {
            // (a restart from the checkpoint of 100 sends 200 and 300 again)
            c.append(end, &[1.0, 2.0, 3.0, 4.0, 90.0]);
        }
        drop(c);
        let text = std::fs::read_to_string(d.join("blocks.csv")).unwrap();
        assert_eq!(text.lines().count(), 4);
        assert!(
            text.ends_with("4,300,1.0000,2.0000,3.0000,4.0000,90.0000\n"),
            "{text}"
        );
        LiveCsv::start(&d, 4, Some(200)).unwrap();
        let text = std::fs::read_to_string(d.join("blocks.csv")).unwrap();
        assert_eq!(text.lines().count(), 3, "{text}");
        assert!(
            text.ends_with("4,200,1.0000,2.0000,3.0000,4.0000,90.0000\n"),
            "{text}"
        );
        std::fs::remove_dir_all(&d).unwrap();
    }
}
