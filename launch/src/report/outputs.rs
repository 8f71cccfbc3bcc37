//! The one writer of a command's folder (a run's, an experiment's, the classic task's, a
//! scaling study's): its text files, its plots and its `summary.json`, in that order.

use crate::files::write_atomic;

/// What a command leaves in its folder (a run's, an experiment's, the classic task's, a scaling
/// study's), written by [`Outputs::write`] alone: every text file atomically, then the plots
/// (one that cannot be drawn is a warning, never a lost result), and `summary.json` last, so
/// that a summary is never newer than the files beside it (a crash part-way leaves the
/// previous summary, each file whole).
pub struct Outputs {
    summary: serde_json::Value,
    /// Text files by name (`blocks.csv`, `report.md`, `scaling.csv`).
    files: Vec<(&'static str, String)>,
    /// Plots by file stem (`<stem>.svg`, `<stem>.png`).
    charts: Vec<(String, crate::report::plot::Chart)>,
}

impl Outputs {
    pub fn new(summary: serde_json::Value) -> Outputs {
        Outputs {
            summary,
            files: Vec::new(),
            charts: Vec::new(),
        }
    }

    /// One more text file, `name` in the folder.
    pub fn file(mut self, name: &'static str, text: String) -> Outputs {
        self.files.push((name, text));
        self
    }

    /// One more plot, `<stem>.svg` and `<stem>.png` in the folder.
    pub fn chart(mut self, stem: impl Into<String>, chart: crate::report::plot::Chart) -> Outputs {
        self.charts.push((stem.into(), chart));
        self
    }

    /// Write everything into `dir`; the summary is returned.
    pub fn write(self, dir: &std::path::Path) -> Result<serde_json::Value, crate::Failure> {
        let io = |p: &std::path::Path, e: std::io::Error| {
            crate::Failure::Io(format!("{}: {e}", p.display()))
        };
        for (name, text) in &self.files {
            let p = dir.join(name);
            write_atomic(&p, text.as_bytes()).map_err(|e| io(&p, e))?;
        }
        for (stem, c) in &self.charts {
            if let Err(e) = crate::report::plot::write_chart(dir, stem, c) {
                eprintln!("warning: plot {stem} not written: {e}");
            }
        }
        let p = dir.join("summary.json");
        let bytes = serde_json::to_vec_pretty(&self.summary)
            .map_err(|e| crate::Failure::Io(format!("{}: {e}", p.display())))?;
        write_atomic(&p, &bytes).map_err(|e| io(&p, e))?;
        Ok(self.summary)
    }
}
