//! `memas._memas`, the native module of the `memas` Python package: a thin PyO3 layer over
//! `memas_launch::env` (the minefield environment) and the records of `memas run`. Python
//! sees types (NumPy arrays, dicts, strings), never a frame or a byte of the protocol; the
//! PettingZoo and Gymnasium classes are written in Python on top (`python/memas/`).

use memas_launch::env::{action_mask, AgentStep, Env, Predators};
use memas_launch::experiments::predators::PredatorSet;
use memas_launch::scenario::{resolve, Scenario};
use memas_world::{Role, Snapshot};
use numpy::{PyArray1, PyArray3, PyArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};

mod agent;

pyo3::create_exception!(
    _memas,
    ConfigError,
    PyValueError,
    "A scenario or a setting MeMAS-P refuses; the message names the key (and the file's line)."
);
pyo3::create_exception!(
    _memas,
    ActionError,
    PyValueError,
    "An action the environment refuses; the message names the mission, the step and the agent."
);

/// The scenario of `scenario` (a file; the default when None) with the `set` overrides
/// (`KEY=VALUE`, as `--set` takes them), the seed, and the frozen predators of a `memas
/// train-predators` folder.
fn scenario(
    scenario: Option<&str>,
    set: Vec<String>,
    seed: Option<u64>,
    predator_set: Option<&str>,
) -> PyResult<Scenario> {
    let mut set = set;
    if let Some(dir) = predator_set {
        set.extend(PredatorSet::at(dir.into()).overrides());
    }
    if let Some(s) = seed {
        set.push(format!("seed={s}"));
    }
    resolve(scenario.map(std::path::Path::new), &set)
        .map_err(|e| ConfigError::new_err(e.to_string()))
}

/// The valid-action mask as PettingZoo has it (int8, one entry per action).
fn mask(valid: memas_world::ActionSet) -> Vec<i8> {
    action_mask(valid).iter().map(|v| *v as i8).collect()
}

fn outcome_name(o: Option<memas_world::Outcome>) -> Option<&'static str> {
    o.map(memas_world::Outcome::name)
}

/// A field as a dict: `width`, `height`, `mines` [(x, y)], `flag` (x, y), and `bodies`, each
/// with `role`, `cell` (x, y), `heading` (0 = N, clockwise) and `outcome` (None while active).
fn snapshot_dict<'py>(py: Python<'py>, s: &Snapshot) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("width", s.field.width)?;
    d.set_item("height", s.field.height)?;
    let mines: Vec<(i32, i32)> = s.field.mine_cells().map(|c| (c.x, c.y)).collect();
    d.set_item("mines", mines)?;
    d.set_item("flag", (s.field.flag.x, s.field.flag.y))?;
    let bodies = PyList::empty(py);
    for b in &s.bodies {
        let e = PyDict::new(py);
        e.set_item(
            "role",
            match b.role {
                Role::Navigator => "navigator",
                Role::Predator => "predator",
            },
        )?;
        e.set_item("cell", (b.cell.x, b.cell.y))?;
        e.set_item("heading", b.heading.index())?;
        e.set_item("outcome", outcome_name(b.ended))?;
        bodies.append(e)?;
    }
    d.set_item("bodies", bodies)?;
    Ok(d)
}

/// One agent's observation as a tuple: (agent: navigators first, then predators, state float32[n], action mask int8[5],
/// reward, active, terminated, truncated, outcome or None, raw readings float32[m]).
fn step_tuple<'py>(py: Python<'py>, s: &AgentStep) -> PyResult<Bound<'py, PyTuple>> {
    let state: Vec<f32> = s.obs.state.iter().map(|v| *v as f32).collect();
    let mask = mask(s.obs.valid);
    let raw: Vec<f32> = s.raw.iter().map(|v| *v as f32).collect();
    (
        s.agent,
        PyArray1::from_vec(py, state),
        PyArray1::from_vec(py, mask),
        s.obs.reward,
        s.obs.active,
        s.terminated(),
        s.truncated(),
        outcome_name(s.obs.outcome),
        PyArray1::from_vec(py, raw),
    )
        .into_pyobject(py)
}

fn steps_list<'py>(py: Python<'py>, steps: &[AgentStep]) -> PyResult<Bound<'py, PyList>> {
    let l = PyList::empty(py);
    for s in steps {
        l.append(step_tuple(py, s)?)?;
    }
    Ok(l)
}

/// The minefield environment (`memas_launch::env::Env`): one mission at a time from the run's
/// mission stream; the caller plays the navigators, the predators play as the scenario says.
#[pyclass(name = "Env", module = "memas._memas")]
struct PyEnv {
    env: Env,
}

#[pymethods]
impl PyEnv {
    /// With `predators_as_agents` the caller plays the predators too, in a phase of their
    /// own after the navigators' (each world step is then two steps).
    #[new]
    #[pyo3(signature = (scenario=None, set=Vec::new(), seed=None, predator_set=None, predators_as_agents=false))]
    fn new(
        scenario: Option<&str>,
        set: Vec<String>,
        seed: Option<u64>,
        predator_set: Option<&str>,
        predators_as_agents: bool,
    ) -> PyResult<Self> {
        let sc = self::scenario(scenario, set, seed, predator_set)?;
        let who = if predators_as_agents {
            Predators::Caller
        } else {
            Predators::Scenario
        };
        let env = Env::with_predators(sc, who).map_err(|e| ConfigError::new_err(e.to_string()))?;
        Ok(PyEnv { env })
    }

    /// The phase the next step takes actions for: "navigators" or "predators".
    #[getter]
    fn phase(&self) -> &'static str {
        match self.env.phase() {
            memas_world::Phase::Navigators => "navigators",
            memas_world::Phase::Predators => "predators",
        }
    }

    #[getter]
    fn navigators(&self) -> usize {
        self.env.scenario().navigators
    }

    #[getter]
    fn predators(&self) -> usize {
        self.env.scenario().predators
    }

    /// Entries of a navigator's state vector (38 in the default scenario).
    #[getter]
    fn state_size(&self) -> usize {
        self.env.layout().len()
    }

    /// Entries of the raw readings (before complement coding).
    #[getter]
    fn raw_size(&self) -> usize {
        self.env.layout().raw_len()
    }

    /// Entries of the global state (`state()`).
    #[getter]
    fn global_state_size(&self) -> usize {
        self.env.state_len()
    }

    #[getter]
    fn max_steps(&self) -> u32 {
        self.env.scenario().field.max_steps
    }

    #[getter]
    fn seed(&self) -> u64 {
        self.env.seed()
    }

    /// The current mission's index in the seed's stream.
    #[getter]
    fn mission(&self) -> u64 {
        self.env.mission_index()
    }

    /// The current step of the mission.
    #[getter]
    fn step_index(&self) -> u32 {
        self.env.step_index()
    }

    #[getter]
    fn is_over(&self) -> bool {
        self.env.is_over()
    }

    /// The resolved scenario as TOML (what `memas run` writes to config/scenario.toml).
    fn scenario_toml(&self) -> String {
        self.env.scenario().to_toml()
    }

    /// The next mission (with `seed`, mission 0 of that seed): every navigator's first
    /// observation.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<Bound<'py, PyList>> {
        let steps = self
            .env
            .reset(seed)
            .map_err(|e| ConfigError::new_err(e.to_string()))?;
        steps_list(py, &steps)
    }

    /// One step: `actions` pairs each acting agent (navigators first, then predators) with its
    /// action (0–4); returns the next observations (those of the agents acting next, and the
    /// last of each whose mission ended).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: Vec<(usize, i64)>,
    ) -> PyResult<Bound<'py, PyList>> {
        let steps = self
            .env
            .step(&actions)
            .map_err(|e| ActionError::new_err(e.to_string()))?;
        steps_list(py, &steps)
    }

    /// The global state (float32), for centralised critics.
    fn state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_vec(py, self.env.state())
    }

    /// The field now, as the acting navigators observe it (after any dead-end turn), as a
    /// dict (None before the first reset).
    fn snapshot<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        self.env
            .snapshot()
            .map(|s| snapshot_dict(py, s))
            .transpose()
    }

    /// The field at the mission's start and after each of its steps (as `memas render` and
    /// `memas.record_run` see them: before the next phase's dead-end turns).
    fn frames<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let l = PyList::empty(py);
        for f in self.env.frames() {
            l.append(snapshot_dict(py, f)?)?;
        }
        Ok(l)
    }

    /// The digest of the missions played since the last seeding, as `memas run` computes it.
    fn digest(&self) -> String {
        self.env.digest()
    }

    /// The field as text.
    fn ansi(&self) -> String {
        self.env.ansi()
    }

    /// The mission so far as `memas render` draws it: uint8[height, width, 3].
    fn rgb<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<u8>>> {
        let sc = self.env.scenario();
        let title = format!(
            "{}: mission {} of seed {}, step {}",
            sc.name,
            self.env.mission_index(),
            self.env.seed(),
            self.env.step_index()
        );
        let (w, h, pixels) = memas_launch::inspect::render::rgb_image(&title, self.env.frames())
            .map_err(pyo3::exceptions::PyRuntimeError::new_err)?;
        let flat = PyArray1::from_vec(py, pixels);
        flat.reshape([h as usize, w as usize, 3])
    }
}

/// The first `missions` missions of `memas run` over the scenario, in this process with the
/// command's code: a list of missions, each a dict with `frames` (the field at the start and
/// after each step) and `actions` (per step, per body, the action applied or None); and the
/// run's digest.
#[pyfunction]
#[pyo3(signature = (missions, scenario=None, set=Vec::new(), seed=None, predator_set=None))]
fn record_run<'py>(
    py: Python<'py>,
    missions: u64,
    scenario: Option<&str>,
    set: Vec<String>,
    seed: Option<u64>,
    predator_set: Option<&str>,
) -> PyResult<(Bound<'py, PyList>, String)> {
    let sc = self::scenario(scenario, set, seed, predator_set)?;
    let (rec, digest) = py
        .detach(|| memas_launch::env::record_run(&sc, missions))
        .map_err(|e| ConfigError::new_err(e.to_string()))?;
    let out = PyList::empty(py);
    for m in &rec {
        let d = PyDict::new(py);
        let frames = PyList::empty(py);
        for f in &m.frames {
            frames.append(snapshot_dict(py, f)?)?;
        }
        d.set_item("frames", frames)?;
        let actions: Vec<Vec<Option<usize>>> = m
            .actions
            .iter()
            .map(|a| a.iter().map(|a| a.map(|a| a.index())).collect())
            .collect();
        d.set_item("actions", actions)?;
        out.append(d)?;
    }
    Ok((out, digest))
}

#[pymodule]
fn _memas(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyEnv>()?;
    m.add_function(wrap_pyfunction!(record_run, m)?)?;
    m.add_function(wrap_pyfunction!(agent::serve_agent, m)?)?;
    m.add_function(wrap_pyfunction!(agent::agent_slot, m)?)?;
    m.add("ConfigError", m.py().get_type::<ConfigError>())?;
    m.add("ActionError", m.py().get_type::<ActionError>())?;
    Ok(())
}
