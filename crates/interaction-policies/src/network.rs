//! The network of one interaction policy (hacr-model.md §9): the word encoder over the
//! subgoal's own instruction, and one stream (`mcr_parity`) or two (`paper`: the action module
//! and the interactive perception module) of language attention with the decoder state, dynamic
//! filters grounding the language in the ego view's features (VL-Ground), and an LSTM cell;
//! then an action head over [`POLICY_ACTIONS`](crate::POLICY_ACTIONS) (the flat baseline's over
//! [`FLAT_ACTIONS`](crate::FLAT_ACTIONS)) and a class head over the 119 object classes.
//!
//! Tensor names follow the fields: `language.*` (hacr-language's encoder), `previous.weight`,
//! `action.{init,key,query,filters,cell}.*` and `class.*` for the two streams (`stream.*` for
//! the single one), `action_head.*`, `class_head.{hidden,out}.*`, `held.weight` (the object
//! in hand's embedding) with [`PolicyConfig::memory`] and `object.weight` (the plan's object's)
//! with [`PolicyConfig::plan_object`].
//!
//! Training builds the network over a `VarMap`, so every op on its weights records the graph
//! a backward pass needs; inference builds it with [`PolicyNet::detached`], over the same
//! weights as plain tensors, and records nothing.

use candle_core::{DType, Tensor};
use candle_nn::rnn::{LSTMConfig, LSTMState, LSTM, RNN};
use candle_nn::{Embedding, Linear, Module, VarBuilder, VarMap};

use hacr_language::{
    instruction_encoder, EncoderConfig, InstructionEncoder, LstmKernel, TokenBatch,
};
use hacr_nn::decoder::{attend, pad_mask, vl_ground};
use hacr_types::N_OBJECT_CLASSES;

use crate::PolicyConfig;

/// One stream: attention over the tokens with the stream's hidden state, filters from the
/// attended language, and the LSTM cell.
#[derive(Debug, Clone)]
struct Stream {
    init: Linear,
    key: Linear,
    query: Linear,
    filters: Linear,
    cell: LSTM,
}

impl Stream {
    fn new(config: &PolicyConfig, vb: VarBuilder) -> candle_core::Result<Stream> {
        let s = config.sizes;
        let language = config.language();
        Ok(Stream {
            init: candle_nn::linear(language, s.hidden, vb.pp("init"))?,
            key: candle_nn::linear(language, s.attention, vb.pp("key"))?,
            query: candle_nn::linear(s.hidden, s.attention, vb.pp("query"))?,
            filters: candle_nn::linear(language, s.filters * config.channels, vb.pp("filters"))?,
            cell: candle_nn::rnn::lstm(
                config.lstm_input(),
                s.hidden,
                LSTMConfig::default(),
                vb.pp("cell"),
            )?,
        })
    }
}

/// The recurrent state of one invocation (or a batch of them): the instruction's token
/// encodings and each stream's keys and LSTM state.
#[derive(Debug, Clone)]
pub struct DecoderState {
    tokens: Tensor,
    /// (B, L) additive attention mask: 0 on tokens, -1e30 on padding.
    pad: Tensor,
    keys: Vec<Tensor>,
    lstm: Vec<LSTMState>,
}

/// The outputs of one step.
#[derive(Debug, Clone)]
pub struct StepOutput {
    /// (B, actions) action logits: 8, or 13 for the flat baseline.
    pub action: Tensor,
    /// (B, 119) class logits.
    pub class: Tensor,
}

pub use hacr_nn::decoder::Dropout;

/// An interaction policy's network.
#[derive(Debug, Clone)]
pub struct PolicyNet {
    language: InstructionEncoder,
    previous: Embedding,
    /// The object in hand's embedding, with [`PolicyConfig::memory`].
    held: Option<Embedding>,
    /// The plan's object's embedding, with [`PolicyConfig::plan_object`].
    object: Option<Embedding>,
    streams: Vec<Stream>,
    action_head: Linear,
    class_hidden: Linear,
    class_out: Linear,
    config: PolicyConfig,
}

impl PolicyNet {
    /// Builds the layers under `vb` (fresh or loaded weights).
    pub fn new(config: &PolicyConfig, vb: VarBuilder) -> candle_core::Result<PolicyNet> {
        let s = config.sizes;
        let encoder = EncoderConfig {
            vocab_size: config.vocab_size,
            embedding: s.embedding,
            hidden: s.language_hidden,
            kernel: LstmKernel::Fused,
        };
        let streams = if config.preset.factorised() {
            vec![
                Stream::new(config, vb.pp("action"))?,
                Stream::new(config, vb.pp("class"))?,
            ]
        } else {
            vec![Stream::new(config, vb.pp("stream"))?]
        };
        let head = config.head_input();
        let actions = config.actions().len();
        let class_embedding = |on: bool, name: &str| match on {
            true => {
                candle_nn::embedding(N_OBJECT_CLASSES, s.action_embedding, vb.pp(name)).map(Some)
            }
            false => Ok(None),
        };
        let held = class_embedding(config.memory, "held")?;
        let object = class_embedding(config.plan_object, "object")?;
        Ok(PolicyNet {
            language: instruction_encoder(&encoder, vb.pp("language"))?,
            previous: candle_nn::embedding(actions + 1, s.action_embedding, vb.pp("previous"))?,
            held,
            object,
            streams,
            action_head: candle_nn::linear(head, actions, vb.pp("action_head"))?,
            class_hidden: candle_nn::linear(
                config.class_input(),
                s.class_hidden,
                vb.pp("class_head.hidden"),
            )?,
            class_out: candle_nn::linear(
                s.class_hidden,
                N_OBJECT_CLASSES,
                vb.pp("class_head.out"),
            )?,
            config: config.clone(),
        })
    }

    /// The network of `config` over `varmap`'s weights detached from autograd, for inference:
    /// the same names, the same storage (a later update of a variable shows here), no
    /// variable, so no op on the weights or on the state records a backward graph.
    pub fn detached(config: &PolicyConfig, varmap: &VarMap) -> candle_core::Result<PolicyNet> {
        PolicyNet::new(config, hacr_nn::detached_var_builder(varmap))
    }

    /// The configuration.
    pub fn config(&self) -> &PolicyConfig {
        &self.config
    }

    /// Encodes the instructions and starts every stream from its pooled encoding (`h_0 =
    /// tanh(W x̂)`, `c_0 = 0`): the state of a fresh invocation.
    pub fn start(&self, tokens: &TokenBatch) -> candle_core::Result<DecoderState> {
        let encoded = self.language.forward(tokens)?;
        let pad = pad_mask(&tokens.mask)?;
        let (b, _) = tokens.ids.dims2()?;
        let mut keys = Vec::new();
        let mut lstm = Vec::new();
        for stream in &self.streams {
            keys.push(stream.key.forward(&encoded.tokens)?.relu()?);
            let h = stream.init.forward(&encoded.pooled)?.tanh()?;
            let c = Tensor::zeros((b, self.config.sizes.hidden), DType::F32, h.device())?;
            lstm.push(LSTMState::new(h, c));
        }
        Ok(DecoderState {
            tokens: encoded.tokens,
            pad,
            keys,
            lstm,
        })
    }

    /// One step: `features` (B, channels, cells) of the current ego view, the previous
    /// action's index (the kind's `start_index` at the first step), the object in hand's class
    /// index (B; background for none; read with [`PolicyConfig::memory`] only) and the plan's
    /// object's (B; read with [`PolicyConfig::plan_object`] only) in, the logits out and
    /// `state` advanced. `dropout` is given in training only.
    pub fn step(
        &self,
        state: &mut DecoderState,
        features: &Tensor,
        previous: &Tensor,
        (held, object): (&Tensor, &Tensor),
        mut dropout: Option<&mut Dropout<'_>>,
    ) -> candle_core::Result<StepOutput> {
        let features = match dropout.as_deref_mut() {
            Some(d) => d.apply(features)?,
            None => features.clone(),
        };
        let previous = self.previous.forward(previous)?;
        let mut heads = Vec::with_capacity(self.streams.len());
        for (i, stream) in self.streams.iter().enumerate() {
            let input = self.stream_input(stream, state, i, &features, &previous)?;
            let next = stream.cell.step(&input, &state.lstm[i])?;
            let next = match dropout.as_deref_mut() {
                Some(d) => LSTMState::new(d.apply(next.h())?, d.apply(next.c())?),
                None => next,
            };
            heads.push(Tensor::cat(&[next.h(), &input], 1)?);
            state.lstm[i] = next;
        }
        let mut class_input = heads.last().expect("at least one stream").clone();
        for (embedding, class) in [(&self.held, held), (&self.object, object)] {
            if let Some(embedding) = embedding {
                class_input = Tensor::cat(&[&class_input, &embedding.forward(class)?], 1)?;
            }
        }
        let class = self
            .class_out
            .forward(&self.class_hidden.forward(&class_input)?.relu()?)?;
        Ok(StepOutput {
            action: self.action_head.forward(&heads[0])?,
            class,
        })
    }

    /// A stream's LSTM input: the view grounded in the attended language, the attended
    /// language and the previous action.
    fn stream_input(
        &self,
        stream: &Stream,
        state: &DecoderState,
        i: usize,
        features: &Tensor,
        previous: &Tensor,
    ) -> candle_core::Result<Tensor> {
        let c = &self.config;
        // Attention over the tokens, queried with the stream's hidden state.
        let query = stream.query.forward(state.lstm[i].h())?.relu()?;
        let attended = attend(&state.keys[i], &query, &state.tokens, &state.pad)?;
        // VL-Ground: unit filters from the language, their responses at every cell.
        let grounded = vl_ground(
            &stream.filters.forward(&attended)?,
            features,
            c.sizes.filters,
        )?;
        Tensor::cat(&[&grounded, &attended, previous], 1)
    }
}
