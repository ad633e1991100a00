//! The navigation policy as the orchestrator and the evaluations call it: an episode's
//! subtasks in, one decision per step from the views' features out, the executed action fed
//! back (P4: the action that ran, after loop escape or obstruction evasion changed it), and
//! the subtask advanced after an interaction. An oracle navigator can stand in behind the same
//! trait.
//!
//! [`LearnedNavigator`] runs the master's network over its weights detached from autograd
//! ([`NavNet::detached`]): over a `VarMap`, every step would record a backward graph that the
//! recurrent state keeps alive to the end of the episode.

use candle_core::{DType, Device, Tensor};

use hacr_language::TokenBatch;
use hacr_types::ObjectClass;

use crate::nav_config::{NavAction, NAV_START_INDEX, NAV_STOP_INDEX};
use crate::nav_net::{u32_tensor, NavState};
use crate::{NavError, NavModel, NavNet};

/// One step's decision.
#[derive(Debug, Clone, PartialEq)]
pub struct NavDecision {
    /// The best-scored action (STOP masked).
    pub action: NavAction,
    /// Every action STOP aside, best first: what obstruction evasion picks its substitute from.
    pub ranked: Vec<NavAction>,
}

/// A navigator: reset per episode, one decision per navigation step.
pub trait Navigator {
    /// Starts an episode of `subtasks` (their texts) with the object class of each (the
    /// ground truth's or the OEM's), at the first subtask.
    fn reset(&mut self, subtasks: &[String], objects: &[ObjectClass]) -> Result<(), NavError>;
    /// Decides from the features (views, channels, cells) of the current views.
    fn act(&mut self, views: &Tensor) -> Result<NavDecision, NavError>;
    /// The action that was executed at this step.
    fn executed(&mut self, action: NavAction);
    /// The interaction of the current subtask is done: read the next subtask (clamped to the
    /// last). The recurrent state carries over.
    fn next_subtask(&mut self);
    /// The subtask read now.
    fn subtask(&self) -> usize;
}

/// The trained master behind [`Navigator`].
pub struct LearnedNavigator {
    model: NavModel,
    /// The model's network over its detached weights, built at the first reset.
    net: Option<NavNet>,
    state: Option<NavState>,
    subtasks: usize,
    subtask: usize,
    previous: usize,
}

impl std::fmt::Debug for LearnedNavigator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LearnedNavigator")
            .field("subtask", &self.subtask)
            .field("subtasks", &self.subtasks)
            .finish_non_exhaustive()
    }
}

impl LearnedNavigator {
    /// Wraps a trained master; it acts on the master's weights detached from autograd, which
    /// share the variables' storage.
    pub fn new(model: NavModel) -> LearnedNavigator {
        LearnedNavigator {
            model,
            net: None,
            state: None,
            subtasks: 0,
            subtask: 0,
            previous: NAV_START_INDEX,
        }
    }

    /// The model.
    pub fn model(&self) -> &NavModel {
        &self.model
    }
}

impl Navigator for LearnedNavigator {
    fn reset(&mut self, subtasks: &[String], objects: &[ObjectClass]) -> Result<(), NavError> {
        if subtasks.is_empty() || subtasks.len() != objects.len() {
            return Err(NavError::Invalid(format!(
                "a navigator needs one object per subtask: {} subtasks, {} objects",
                subtasks.len(),
                objects.len()
            )));
        }
        let ids: Vec<Vec<u32>> = subtasks
            .iter()
            .map(|t| self.model.vocab.encode(t))
            .collect();
        let refs: Vec<&[u32]> = ids.iter().map(Vec::as_slice).collect();
        let tokens = TokenBatch::new(&refs, 0, &Device::Cpu)?;
        let classes: Vec<u32> = objects.iter().map(|o| o.index() as u32).collect();
        let net = match self.net.take() {
            Some(net) => net,
            None => NavNet::detached(self.model.config(), &self.model.varmap)?,
        };
        let net = self.net.insert(net);
        self.state = Some(net.start(&tokens, &u32_tensor(&classes)?, &u32_tensor(&[0])?)?);
        self.subtasks = subtasks.len();
        self.subtask = 0;
        self.previous = NAV_START_INDEX;
        Ok(())
    }

    fn act(&mut self, views: &Tensor) -> Result<NavDecision, NavError> {
        let (Some(net), Some(state)) = (&self.net, self.state.as_mut()) else {
            return Err(NavError::Invalid("act before reset".into()));
        };
        let config = net.config();
        let views = match config.views {
            crate::Views::Panoramic => views.clone(),
            crate::Views::EgoOnly => views.narrow(0, 0, 1)?,
        };
        let out = net.step(
            state,
            &u32_tensor(&[self.subtask as u32])?,
            &views.unsqueeze(0)?.to_dtype(DType::F32)?,
            &u32_tensor(&[self.previous as u32])?,
            None,
        )?;
        let scores: Vec<f32> = out.action.squeeze(0)?.to_vec1()?;
        let mut ranked: Vec<usize> = (0..scores.len()).filter(|&i| i != NAV_STOP_INDEX).collect();
        ranked.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]).then(a.cmp(&b)));
        let ranked: Vec<NavAction> = ranked
            .into_iter()
            .filter_map(NavAction::from_index)
            .collect();
        Ok(NavDecision {
            action: ranked[0],
            ranked,
        })
    }

    fn executed(&mut self, action: NavAction) {
        self.previous = action.index();
    }

    fn next_subtask(&mut self) {
        self.subtask = (self.subtask + 1).min(self.subtasks.saturating_sub(1));
    }

    fn subtask(&self) -> usize {
        self.subtask
    }
}
