//! Every relative link of every Markdown file in the checkout leads to a file that is there
//! (issue 34: fifteen image links of stored reports pointed to plots never committed).

use std::path::Path;

use crate::layout::files_under;

/// The targets of the links `[text](target)` and `![alt](target)` in `text` that name a file
/// of the checkout (no scheme, not only an anchor), without their anchors.
fn relative_links(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    for (i, _) in text.match_indices("](") {
        let rest = &text[i + 2..];
        let Some(end) = rest.find(')') else { continue };
        let target = rest[..end].split_whitespace().next().unwrap_or("");
        let file = target.split('#').next().unwrap_or("");
        let scheme = file
            .split_once(':')
            .is_some_and(|(s, _)| !s.is_empty() && s.chars().all(|c| c.is_ascii_alphabetic()));
        if !file.is_empty() && !scheme {
            out.push(file.to_string());
        }
    }
    out
}

#[test]
fn every_relative_link_of_the_docs_leads_to_a_file() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let files = files_under(&root, ".md");
    assert!(files.len() > 20, "{} Markdown files", files.len());
    let mut dead = Vec::new();
    let mut seen = 0;
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        for link in relative_links(&text) {
            seen += 1;
            if !f.parent().unwrap().join(&link).exists() {
                let at = f.strip_prefix(&root).unwrap_or(f).display().to_string();
                dead.push(format!("{at}: {link}"));
            }
        }
    }
    assert!(seen > 50, "only {seen} links read");
    assert!(
        dead.is_empty(),
        "links to files that are not there:\n{}",
        dead.join("\n")
    );
}

#[test]
fn links_are_read_as_written() {
    assert_eq!(
        relative_links("[a](x.md#s) ![p](fig.png) [w](https://e.org) [h](#top) [m](mailto:a@b)"),
        ["x.md", "fig.png"]
    );
}
