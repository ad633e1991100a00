//! What the orchestrator calls: a policy gets an observation and answers an action and an
//! object class, from a fresh state at every invocation. A trained network and an expert replay
//! both implement it. A trained network acts on its weights detached from autograd
//! ([`PolicyNet::detached`](crate::PolicyNet::detached)): over a `VarMap`, every step would
//! record a backward graph that the recurrent state keeps alive to the end of the invocation.

use std::sync::Arc;

use candle_core::{Device, Tensor, D};

use hacr_language::TokenBatch;
use hacr_types::{LowAction, ObjectClass, Observation};
use hacr_vision::{Backbone, ChannelShuffle};

use crate::network::DecoderState;
use crate::{in_hand_after, PolicyError, PolicyModel, PolicyNet};

/// One step of a policy: an interaction action (any action for the flat baseline), or `Stop`,
/// and the class of its target.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PolicyStep {
    /// The action; `Stop` hands control back.
    pub action: LowAction,
    /// The class the masker is asked for (ignored with `Stop`).
    pub class: ObjectClass,
}

/// What an invocation starts from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Invocation<'a> {
    /// The subgoal's own instruction.
    pub instruction: &'a str,
    /// The class of the object in hand (background for none): what the agent's own Pickups and
    /// Puts say it carries.
    pub held: ObjectClass,
    /// The plan's object for the subtask (the OEM's class, or its oracle's; background for
    /// none).
    pub object: ObjectClass,
}

impl<'a> Invocation<'a> {
    /// An invocation on `instruction` with empty hands and no plan object.
    pub fn bare(instruction: &'a str) -> Invocation<'a> {
        Invocation {
            instruction,
            held: ObjectClass::BACKGROUND,
            object: ObjectClass::BACKGROUND,
        }
    }
}

/// An interaction policy as the orchestrator and the subgoal evaluation drive it.
pub trait InteractionPolicy {
    /// Starts an invocation; nothing of an earlier invocation is kept.
    fn reset(&mut self, invocation: Invocation<'_>) -> Result<(), PolicyError>;

    /// The next step given the current ego observation (the first call sees the frame the
    /// invocation starts on).
    fn act(&mut self, observation: &Observation) -> Result<PolicyStep, PolicyError>;

    /// Actions one invocation may take before the caller cuts it off.
    fn max_steps(&self) -> usize {
        20
    }
}

/// A trained policy with the frozen encoder its features come from. Clones share the weights,
/// so one per worker is cheap.
#[derive(Debug, Clone)]
pub struct LearnedPolicy {
    model: Arc<PolicyModel>,
    /// The model's network over its detached weights (sharing the variables' storage).
    net: Arc<PolicyNet>,
    encoder: Arc<Backbone>,
    state: Option<DecoderState>,
    previous: usize,
    /// The object in hand, as the invocation started with it and its own Pickups changed it.
    held: ObjectClass,
    /// The plan's object of the invocation.
    object: ObjectClass,
}

impl LearnedPolicy {
    /// A policy over `model` reading features from `encoder`, whose channels must be the ones
    /// it was trained on. It acts on the model's weights detached from autograd.
    pub fn new(
        model: Arc<PolicyModel>,
        encoder: Arc<Backbone>,
    ) -> Result<LearnedPolicy, PolicyError> {
        let want = model.config().channels;
        if encoder.channels() != want {
            return Err(PolicyError::Invalid(format!(
                "the {} policy reads {want}-channel features, the encoder gives {}",
                model.config().kind,
                encoder.channels()
            )));
        }
        let previous = model.config().start_index();
        let net = Arc::new(PolicyNet::detached(model.config(), &model.varmap)?);
        Ok(LearnedPolicy {
            model,
            net,
            encoder,
            state: None,
            previous,
            held: ObjectClass::BACKGROUND,
            object: ObjectClass::BACKGROUND,
        })
    }

    /// The model.
    pub fn model(&self) -> &PolicyModel {
        &self.model
    }
}

impl InteractionPolicy for LearnedPolicy {
    fn reset(&mut self, invocation: Invocation<'_>) -> Result<(), PolicyError> {
        let ids = self.model.vocab.encode(invocation.instruction);
        let tokens = TokenBatch::new(&[ids.as_slice()], 0, &Device::Cpu)?;
        self.state = Some(self.net.start(&tokens)?);
        self.previous = self.model.config().start_index();
        self.held = invocation.held;
        self.object = invocation.object;
        Ok(())
    }

    fn act(&mut self, observation: &Observation) -> Result<PolicyStep, PolicyError> {
        let state = self
            .state
            .as_mut()
            .ok_or_else(|| PolicyError::Invalid("act before reset".into()))?;
        let config = self.model.config();
        let features = self
            .encoder
            .encode(&[&observation.rgb], ChannelShuffle::IDENTITY)?
            .reshape((1, config.channels, config.cells))?;
        let previous = Tensor::new(&[self.previous as u32], &Device::Cpu)?;
        let held = Tensor::new(&[self.held.index() as u32], &Device::Cpu)?;
        let object = Tensor::new(&[self.object.index() as u32], &Device::Cpu)?;
        let out = self
            .net
            .step(state, &features, &previous, (&held, &object), None)?;
        let action = out
            .action
            .argmax(D::Minus1)?
            .squeeze(0)?
            .to_scalar::<u32>()? as usize;
        // Background is never a target: the class is the best of the others.
        let class = out
            .class
            .squeeze(0)?
            .narrow(0, 1, hacr_types::N_OBJECT_CLASSES - 1)?;
        let class = class.argmax(D::Minus1)?.to_scalar::<u32>()? as usize + 1;
        self.previous = action;
        let step = PolicyStep {
            action: config.actions()[action],
            class: ObjectClass::from_index(class).expect("an index of the 119 classes"),
        };
        self.held = in_hand_after(self.held, step.action, step.class);
        Ok(step)
    }

    fn max_steps(&self) -> usize {
        self.model.config().max_steps
    }
}

/// The expert's own steps of a subgoal, replayed whatever is observed, then STOP: the
/// stand-in that measures everything but the policy.
#[derive(Debug, Clone)]
pub struct ExpertReplay {
    steps: Vec<PolicyStep>,
    at: usize,
}

impl ExpertReplay {
    /// A replay of `steps`.
    pub fn new(steps: Vec<PolicyStep>) -> ExpertReplay {
        ExpertReplay { steps, at: 0 }
    }
}

impl InteractionPolicy for ExpertReplay {
    fn reset(&mut self, _invocation: Invocation<'_>) -> Result<(), PolicyError> {
        self.at = 0;
        Ok(())
    }

    fn act(&mut self, _observation: &Observation) -> Result<PolicyStep, PolicyError> {
        let step = self.steps.get(self.at).copied().unwrap_or(PolicyStep {
            action: LowAction::Stop,
            class: ObjectClass::BACKGROUND,
        });
        self.at += 1;
        Ok(step)
    }
}
