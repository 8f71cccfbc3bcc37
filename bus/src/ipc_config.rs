//! A run's iceoryx2 configuration, loaded explicitly and checked key by key: the run's own
//! prefix, each domain's prefix and root path in a run over hosts, and the node list of a
//! prefix (who is alive, whose resources are stale). The transport itself is `ipc/`.

use std::path::Path;

use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;

use crate::ipc::{ipc_err, Config};
use crate::transport::BusError;

/// Check every key of an iceoryx2 TOML file against the keys iceoryx2 0.10 knows (it ignores
/// unknown keys silently, which would hide a misspelt setting). The error names the key.
pub fn validate_config_text(text: &str) -> Result<(), String> {
    let file: toml::Table = text.parse().map_err(|e: toml::de::Error| e.to_string())?;
    let known_text = toml::to_string(&Config::default()).map_err(|e| e.to_string())?;
    let known: toml::Table = known_text
        .parse()
        .map_err(|e: toml::de::Error| e.to_string())?;
    fn walk(file: &toml::Table, known: &toml::Table, path: &str) -> Result<(), String> {
        for (k, v) in file {
            let full = if path.is_empty() {
                k.clone()
            } else {
                format!("{path}.{k}")
            };
            match known.get(k) {
                None => return Err(format!("unknown key `{full}`")),
                Some(toml::Value::Table(kt)) => match v {
                    toml::Value::Table(ft) => walk(ft, kt, &full)?,
                    _ => return Err(format!("`{full}` must be a table")),
                },
                Some(_) => {
                    if v.is_table() {
                        return Err(format!("`{full}` must not be a table"));
                    }
                }
            }
        }
        Ok(())
    }
    walk(&file, &known, "")
}

/// Load a run's resolved config (`<run dir>/config/iceoryx2.toml`) as it is.
pub fn load_run_config(path: &Path) -> Result<Config, BusError> {
    let fp = FilePath::new(path.to_string_lossy().as_bytes())
        .map_err(|e| BusError::Config(format!("{}: {e:?}", path.display())))?;
    Config::from_file(&fp).map_err(|e| BusError::Config(format!("{}: {e:?}", path.display())))
}

/// Load `path` (validated), and give it the run's prefix `iox2_<run>_`.
pub fn load_config(path: &Path, run: &str) -> Result<Config, BusError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| BusError::Config(format!("{}: {e}", path.display())))?;
    validate_config_text(&text)
        .map_err(|e| BusError::Config(format!("{}: {e}", path.display())))?;
    let fp = FilePath::new(path.to_string_lossy().as_bytes())
        .map_err(|e| BusError::Config(format!("{}: {e:?}", path.display())))?;
    let mut cfg = Config::from_file(&fp)
        .map_err(|e| BusError::Config(format!("{}: {e:?}", path.display())))?;
    set_prefix(&mut cfg, run)?;
    Ok(cfg)
}

/// [`load_config`], in domain `domain` of the run (the crate memas-bridge): domain 0 is the run's own
/// prefix and root path — a run on one host has no other — and domain `d` has the prefix
/// `iox2_<run>_d<d>_` and a root path of its own below the file's, so that no shared memory,
/// node or service of one domain is another's.
pub fn load_domain_config(path: &Path, run: &str, domain: usize) -> Result<Config, BusError> {
    let mut cfg = load_config(path, run)?;
    if domain > 0 {
        let prefix = domain_prefix(run, domain);
        cfg.global.prefix = FileName::new(prefix.as_bytes())
            .map_err(|e| BusError::Config(format!("domain prefix {prefix:?}: {e:?}")))?;
        let mut root = *cfg.global.root_path();
        let entry = iceoryx2::prelude::Path::new(prefix.trim_end_matches('_').as_bytes())
            .map_err(|e| BusError::Config(format!("domain folder {prefix:?}: {e:?}")))?;
        root.add_path_entry(&entry)
            .map_err(|e| BusError::Config(format!("domain root path: {e:?}")))?;
        cfg.global.set_root_path(&root);
    }
    Ok(cfg)
}

/// The folder under which `cfg`'s nodes and services keep their files.
pub fn root_path(cfg: &Config) -> std::path::PathBuf {
    std::path::PathBuf::from(String::from_utf8_lossy(cfg.global.root_path().as_bytes()).as_ref())
}

/// The prefix of domain `domain` of a run: the run's own for the first, `iox2_<run>_d<d>_`
/// for the others.
pub fn domain_prefix(run: &str, domain: usize) -> String {
    match domain {
        0 => prefix_of(run),
        d => format!("{}d{d}_", prefix_of(run)),
    }
}

/// The prefix of a run: `iox2_<run>_`.
pub fn prefix_of(run: &str) -> String {
    format!("iox2_{run}_")
}

pub fn set_prefix(cfg: &mut Config, run: &str) -> Result<(), BusError> {
    cfg.global.prefix = FileName::new(prefix_of(run).as_bytes())
        .map_err(|e| BusError::Config(format!("run id {run:?} is not a valid prefix: {e:?}")))?;
    Ok(())
}

/// The resolved config as TOML (written to `<run dir>/config/iceoryx2.toml` for `iox2`).
pub fn config_toml(cfg: &Config) -> Result<String, BusError> {
    toml::to_string(cfg).map_err(|e| BusError::Config(e.to_string()))
}

/// A process known to iceoryx2 in a run's prefix.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeInfo {
    pub name: String,
    pub pid: Option<u32>,
    pub alive: bool,
    /// iceoryx2's id of the node, as [`Latest::ports`](crate::ipc::Latest::ports) names it.
    pub id: String,
}

/// Every node of the config's prefix; dead ones are listed (and, with `clean`, their stale
/// resources removed).
pub fn list_nodes(cfg: &Config, clean: bool) -> Result<Vec<NodeInfo>, BusError> {
    let mut out = Vec::new();
    iceoryx2::node::Node::<ipc::Service>::list(cfg, |state| {
        let (details, alive, id) = match &state {
            NodeState::Alive(v) => (v.details(), true, v.id().to_string()),
            NodeState::Dead(v) => (v.details(), false, v.id().to_string()),
            _ => return CallbackProgression::Continue,
        };
        let (name, pid) = describe(details);
        out.push(NodeInfo {
            name,
            pid,
            alive,
            id,
        });
        if let (NodeState::Dead(v), true) = (state, clean) {
            let _ = v.try_remove_stale_resources();
        }
        CallbackProgression::Continue
    })
    .map_err(|e| ipc_err("node list", e))?;
    Ok(out)
}

fn describe(d: &Option<iceoryx2::node::NodeDetails>) -> (String, Option<u32>) {
    match d {
        Some(d) => (
            d.name().as_str().to_string(),
            Some(d.process_id().value() as u32),
        ),
        None => ("?".into(), None),
    }
}
