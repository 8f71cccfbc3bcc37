//! A predictor in a checkpoint: what of it changes during a run ([`PredictorState`]); its
//! models are a function of D and the seed, rebuilt on restore, and a checkpoint of another
//! number of models is refused.

use super::{OnlineModel, Pending, PredictionCounters, Predictor, Taught};
use memas_world::rng::StreamRng;

/// What of a [`Predictor`] changes during a run (a checkpoint holds it; the models are a
/// function of D and the seed, rebuilt on restore).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct PredictorState {
    conf: Vec<i32>,
    eps_model: f64,
    events: u64,
    rng: StreamRng,
    pending: Vec<Pending>,
    now: (u64, u32),
    counters: PredictionCounters,
    model_moves: Vec<(u64, u64)>,
    online: Option<OnlineModel>,
    taught: Vec<Taught>,
}

impl Predictor {
    /// Its state for a checkpoint.
    pub fn state(&self) -> PredictorState {
        PredictorState {
            conf: self.conf.clone(),
            eps_model: self.eps_model,
            events: self.events,
            rng: self.rng.clone(),
            pending: self.pending.clone(),
            now: self.now,
            counters: self.counters,
            model_moves: self.model_moves.clone(),
            online: self.online.clone(),
            taught: self.taught.clone(),
        }
    }

    /// Go on from a checkpoint's state; refused when it holds another number of models.
    pub fn set_state(&mut self, s: PredictorState) -> Result<(), String> {
        if s.conf.len() != self.conf.len()
            || s.model_moves.len() != self.conf.len()
            || s.pending.iter().any(|p| p.model >= self.conf.len())
            || s.online.is_some() != self.online.is_some()
        {
            let online = |o: bool| if o { " (online included)" } else { "" };
            return Err(format!(
                "checkpoint has {} model confidences{}, this navigator {} models{}",
                s.conf.len(),
                online(s.online.is_some()),
                self.conf.len(),
                online(self.online.is_some()),
            ));
        }
        self.conf = s.conf;
        self.eps_model = s.eps_model;
        self.events = s.events;
        self.rng = s.rng;
        self.pending = s.pending;
        self.now = s.now;
        // MT too: the run's training time is the first measurement, not the retraining's
        self.counters = s.counters;
        self.model_moves = s.model_moves;
        self.online = s.online;
        self.taught = s.taught;
        Ok(())
    }
}
