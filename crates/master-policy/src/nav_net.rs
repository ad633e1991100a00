//! The navigation policy's network (hacr-model.md §6, §7): the word encoder over each subtask's
//! text, attention over its tokens queried by the decoder state, one bank of dynamic filters
//! grounding the attended language in every view's features (VL-Ground), the subtask's object
//! class through an embedding and a projection, the previous action's embedding, an LSTM cell,
//! the action head over [`NavAction`](crate::NavAction)s and the two progress monitors.
//!
//! An episode's subtasks are encoded once, at [`NavNet::start`]; each step names, per batch
//! row, the subtask it reads, so switching subtasks swaps the language and the object while
//! the LSTM state carries over.
//!
//! Tensor names follow the fields: `language.*` (hacr-language's encoder), `init`, `key`,
//! `query`, `filters`, `object.{embedding,projection}`, `previous`, `cell.{weight,bias}`
//! (`weight` = `[W_ih | W_hh]`, gate order i, f, g, o), `head`, `monitor.{subgoal,progress}`.
//!
//! Training builds the network over a `VarMap`, so every op on its weights records the graph
//! a backward pass needs; inference builds it with [`NavNet::detached`], over the same weights
//! as plain tensors, and records nothing.

use candle_core::{Device, Tensor};
use candle_nn::{Embedding, Init, Linear, Module, VarBuilder, VarMap};

use hacr_language::{
    instruction_encoder, lstm_cell_composed, EncoderConfig, FusedLstmCell, InstructionEncoder,
    LstmKernel, TokenBatch,
};
use hacr_nn::decoder::{attend, pad_mask, vl_ground, Dropout};
use hacr_types::N_OBJECT_CLASSES;

use crate::nav_config::{CellKernel, NavConfig, NAV_PREVIOUS_ROWS};

/// The master's network.
#[derive(Debug, Clone)]
pub struct NavNet {
    language: InstructionEncoder,
    init: Linear,
    key: Linear,
    query: Linear,
    filters: Linear,
    object_embedding: Embedding,
    object_projection: Linear,
    previous: Embedding,
    cell_weight: Tensor,
    cell_bias: Tensor,
    head: Linear,
    subgoal_monitor: Linear,
    progress_monitor: Linear,
    config: NavConfig,
}

/// The state of a batch of episodes: every subtask's token encodings, keys, padding mask and
/// projected object (one row per subtask of every episode), and each episode's LSTM state.
pub struct NavState {
    tokens: Tensor,
    pad: Tensor,
    keys: Tensor,
    objects: Tensor,
    h: Tensor,
    c: Tensor,
    cell: Option<FusedLstmCell>,
}

impl std::fmt::Debug for NavState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NavState")
            .field("subtasks", &self.tokens.dims())
            .field("h", &self.h.dims())
            .finish_non_exhaustive()
    }
}

/// The outputs of one step.
#[derive(Debug, Clone)]
pub struct NavOutput {
    /// (B, 6 or 7) action logits.
    pub action: Tensor,
    /// (B) the subgoal monitor's estimate, in (0, 1).
    pub subgoal: Tensor,
    /// (B) the progress monitor's estimate, in (0, 1).
    pub progress: Tensor,
}

impl NavNet {
    /// Builds the layers under `vb` (fresh or loaded weights).
    pub fn new(config: &NavConfig, vb: VarBuilder) -> candle_core::Result<NavNet> {
        let s = config.sizes;
        let language = config.language();
        let encoder = EncoderConfig {
            vocab_size: config.vocab_size,
            embedding: s.embedding,
            hidden: s.language_hidden,
            kernel: LstmKernel::Fused,
        };
        let (input, hidden) = (config.lstm_input(), s.hidden);
        // PyTorch's LSTM initialisation: uniform in +-1/sqrt(H).
        let bound = 1.0 / (hidden as f64).sqrt();
        let uniform = Init::Uniform {
            lo: -bound,
            up: bound,
        };
        let cell = vb.pp("cell");
        let head = config.head_input();
        Ok(NavNet {
            language: instruction_encoder(&encoder, vb.pp("language"))?,
            init: candle_nn::linear(language, hidden, vb.pp("init"))?,
            key: candle_nn::linear(language, s.attention, vb.pp("key"))?,
            query: candle_nn::linear(hidden, s.attention, vb.pp("query"))?,
            filters: candle_nn::linear(language, s.filters * config.channels, vb.pp("filters"))?,
            object_embedding: candle_nn::embedding(
                N_OBJECT_CLASSES,
                s.object_embedding,
                vb.pp("object.embedding"),
            )?,
            object_projection: candle_nn::linear(
                s.object_embedding,
                s.object_projection,
                vb.pp("object.projection"),
            )?,
            previous: candle_nn::embedding(
                NAV_PREVIOUS_ROWS,
                s.action_embedding,
                vb.pp("previous"),
            )?,
            cell_weight: cell.get_with_hints((4 * hidden, input + hidden), "weight", uniform)?,
            cell_bias: cell.get_with_hints(4 * hidden, "bias", uniform)?,
            head: candle_nn::linear(head, config.actions(), vb.pp("head"))?,
            subgoal_monitor: candle_nn::linear(head, 1, vb.pp("monitor.subgoal"))?,
            progress_monitor: candle_nn::linear(head, 1, vb.pp("monitor.progress"))?,
            config: config.clone(),
        })
    }

    /// The network of `config` over `varmap`'s weights detached from autograd, for inference:
    /// the same names, the same storage (a later update of a variable shows here), no
    /// variable, so no op on the weights or on the state records a backward graph.
    pub fn detached(config: &NavConfig, varmap: &VarMap) -> candle_core::Result<NavNet> {
        NavNet::new(config, hacr_nn::detached_var_builder(varmap))
    }

    /// The configuration.
    pub fn config(&self) -> &NavConfig {
        &self.config
    }

    /// Encodes every subtask of a batch of episodes (`subtasks`, one row per subtask, with
    /// `objects` (N) their object classes) and starts each episode from the pooled encoding of
    /// its first subtask (`first` (B), rows of `subtasks`): `h_0 = tanh(W x̂)`, `c_0 = 0`.
    pub fn start(
        &self,
        subtasks: &TokenBatch,
        objects: &Tensor,
        first: &Tensor,
    ) -> candle_core::Result<NavState> {
        let encoded = self.language.forward(subtasks)?;
        let keys = self.key.forward(&encoded.tokens)?.relu()?;
        let objects = self
            .object_projection
            .forward(&self.object_embedding.forward(objects)?)?;
        let h = self
            .init
            .forward(&encoded.pooled.index_select(first, 0)?)?
            .tanh()?;
        let c = h.zeros_like()?;
        let cell = match self.config.kernel {
            CellKernel::Fused => Some(FusedLstmCell::new(&self.cell_weight, &self.cell_bias)?),
            CellKernel::Composed => None,
        };
        Ok(NavState {
            tokens: encoded.tokens,
            pad: pad_mask(&subtasks.mask)?,
            keys,
            objects,
            h,
            c,
            cell,
        })
    }

    /// One step of every episode: `subtask` (B) the row of the subtask each reads now,
    /// `views` (B, V, channels, cells) the features of its views, `previous` (B) the previous
    /// action's index (`NAV_START_INDEX` at the first step). `dropout` in training only.
    pub fn step(
        &self,
        state: &mut NavState,
        subtask: &Tensor,
        views: &Tensor,
        previous: &Tensor,
        mut dropout: Option<&mut Dropout<'_>>,
    ) -> candle_core::Result<NavOutput> {
        let c = &self.config;
        let (b, v, channels, cells) = views.dims4()?;
        if v != c.views.count() || channels != c.channels || cells != c.cells {
            candle_core::bail!(
                "navigation step: views of shape {:?}, the master was built for ({}, {}, {})",
                views.dims(),
                c.views.count(),
                c.channels,
                c.cells
            );
        }
        let views = match dropout.as_deref_mut() {
            Some(d) => d.apply(views)?,
            None => views.clone(),
        };
        // Every view's cells side by side under one filter bank: (B, C, V K).
        let views = views
            .transpose(1, 2)?
            .contiguous()?
            .reshape((b, channels, v * cells))?;
        let query = self.query.forward(&state.h)?.relu()?;
        let attended = attend(
            &state.keys.index_select(subtask, 0)?,
            &query,
            &state.tokens.index_select(subtask, 0)?,
            &state.pad.index_select(subtask, 0)?,
        )?;
        let grounded = vl_ground(&self.filters.forward(&attended)?, &views, c.sizes.filters)?;
        let input = Tensor::cat(
            &[
                &grounded,
                &attended,
                &self.previous.forward(previous)?,
                &state.objects.index_select(subtask, 0)?,
            ],
            1,
        )?;
        let (h, cell) = match &state.cell {
            Some(fused) => fused.step(&input, &state.h, &state.c)?,
            None => lstm_cell_composed(
                &input,
                &state.h,
                &state.c,
                &self.cell_weight,
                &self.cell_bias,
            )?,
        };
        let (h, cell) = match dropout {
            Some(d) => (d.apply(&h)?, d.apply(&cell)?),
            None => (h, cell),
        };
        let head = Tensor::cat(&[&h, &input], 1)?;
        state.h = h;
        state.c = cell;
        let monitor = |layer: &Linear| -> candle_core::Result<Tensor> {
            candle_nn::ops::sigmoid(&layer.forward(&head)?)?.squeeze(1)
        };
        Ok(NavOutput {
            action: self.head.forward(&head)?,
            subgoal: monitor(&self.subgoal_monitor)?,
            progress: monitor(&self.progress_monitor)?,
        })
    }
}

/// A (N) class-index tensor.
pub(crate) fn u32_tensor(values: &[u32]) -> candle_core::Result<Tensor> {
    Tensor::from_vec(values.to_vec(), values.len(), &Device::Cpu)
}
