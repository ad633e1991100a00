//! Adam (Kingma and Ba, 2015) over candle `Var`s, with state that can be saved and restored, so a
//! resumed run continues exactly (candle's `AdamW` keeps its moments private).

use std::collections::HashMap;
use std::path::Path;

use std::sync::Mutex;

use candle_core::{backprop::GradStore, CpuStorage, InplaceOp2, Layout, Result, Tensor, Var};
use candle_nn::VarMap;
use rayon::prelude::*;

use crate::storage::slice_f32;

/// Adam's hyper-parameters.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AdamConfig {
    /// Learning rate.
    pub lr: f64,
    /// First-moment decay.
    pub beta1: f64,
    /// Second-moment decay.
    pub beta2: f64,
    /// Denominator term.
    pub eps: f64,
}

impl Default for AdamConfig {
    fn default() -> AdamConfig {
        AdamConfig {
            lr: 1e-3,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        }
    }
}

/// Adam over named variables.
///
/// The moments live in plain vectors and each variable is updated in one pass over its values,
/// instead of a dozen tensor operations that each allocate a temporary.
#[derive(Debug)]
pub struct Adam {
    vars: Vec<(String, Var)>,
    m: Vec<Vec<f32>>,
    v: Vec<Vec<f32>>,
    step: usize,
    /// Hyper-parameters; `lr` may be changed between steps (schedules).
    pub config: AdamConfig,
}

impl Adam {
    /// Adam over `vars` (sorted by name so the state file is stable).
    pub fn new(mut vars: Vec<(String, Var)>, config: AdamConfig) -> Result<Adam> {
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        let m: Vec<Vec<f32>> = vars
            .iter()
            .map(|(_, v)| vec![0f32; v.elem_count()])
            .collect();
        let v = m.clone();
        Ok(Adam {
            vars,
            m,
            v,
            step: 0,
            config,
        })
    }

    /// Steps taken so far.
    pub fn steps(&self) -> usize {
        self.step
    }

    /// One update from the gradients; variables without a gradient are left alone.
    pub fn step(&mut self, grads: &GradStore) -> Result<()> {
        self.step += 1;
        let AdamConfig {
            lr,
            beta1,
            beta2,
            eps,
        } = self.config;
        let bias1 = 1.0 - beta1.powi(self.step as i32);
        let bias2 = 1.0 - beta2.powi(self.step as i32);
        let (b1, b2) = (beta1 as f32, beta2 as f32);
        // Bias corrections folded into the step size and epsilon, as in the paper's Algorithm 1.
        let step_size = (lr * bias2.sqrt() / bias1) as f32;
        let eps_hat = (eps * bias2.sqrt()) as f32;
        // Each variable is updated in place, in one pass, with the variables spread over rayon's
        // threads.
        self.vars
            .par_iter()
            .zip(self.m.par_iter_mut())
            .zip(self.v.par_iter_mut())
            .try_for_each(|(((_, var), m), v)| -> Result<()> {
                let Some(g) = grads.get(var.as_tensor()) else {
                    return Ok(());
                };
                let update = AdamUpdate {
                    moments: Mutex::new((m.as_mut_slice(), v.as_mut_slice())),
                    b1,
                    b2,
                    step_size,
                    eps_hat,
                };
                var.as_tensor().inplace_op2(&g.contiguous()?, &update)
            })?;
        Ok(())
    }

    /// The optimizer state as named tensors (`m.<var>`, `v.<var>`, `step`).
    pub fn state(&self) -> Result<HashMap<String, Tensor>> {
        let mut state = HashMap::new();
        for (i, (name, var)) in self.vars.iter().enumerate() {
            state.insert(
                format!("m.{name}"),
                Tensor::from_slice(&self.m[i], var.shape(), var.device())?,
            );
            state.insert(
                format!("v.{name}"),
                Tensor::from_slice(&self.v[i], var.shape(), var.device())?,
            );
        }
        let device = self
            .vars
            .first()
            .map(|(_, v)| v.device().clone())
            .unwrap_or(candle_core::Device::Cpu);
        state.insert(
            "step".to_string(),
            Tensor::new(&[self.step as u32], &device)?,
        );
        Ok(state)
    }

    /// Restores the state written by [`Adam::state`] (saved with `candle_core::safetensors`).
    pub fn load_state(&mut self, path: &Path) -> std::result::Result<(), crate::NnError> {
        let bad = |message: String| crate::NnError::Checkpoint {
            path: path.to_path_buf(),
            message,
        };
        let device = self
            .vars
            .first()
            .map(|(_, v)| v.device().clone())
            .unwrap_or(candle_core::Device::Cpu);
        let state = candle_core::safetensors::load(path, &device)?;
        for (i, (name, var)) in self.vars.iter().enumerate() {
            for (slot, prefix) in [(&mut self.m[i], "m"), (&mut self.v[i], "v")] {
                let key = format!("{prefix}.{name}");
                let t = state
                    .get(&key)
                    .ok_or_else(|| bad(format!("optimizer tensor {key} is missing")))?;
                if t.dims() != var.dims() {
                    return Err(bad(format!(
                        "optimizer tensor {key} has shape {:?}, the model {:?}",
                        t.dims(),
                        var.dims()
                    )));
                }
                *slot = t.flatten_all()?.to_vec1::<f32>()?;
            }
        }
        let step = state
            .get("step")
            .ok_or_else(|| bad("optimizer tensor step is missing".into()))?;
        self.step = step.to_vec1::<u32>()?.first().copied().unwrap_or(0) as usize;
        Ok(())
    }
}

/// Elements per parallel piece of one variable's update.
const ADAM_CHUNK: usize = 1 << 16;

/// One Adam update of one variable, in place in the variable's storage.
struct AdamUpdate<'a> {
    moments: Mutex<(&'a mut [f32], &'a mut [f32])>,
    b1: f32,
    b2: f32,
    step_size: f32,
    eps_hat: f32,
}

impl InplaceOp2 for AdamUpdate<'_> {
    fn name(&self) -> &'static str {
        "adam-update"
    }

    fn cpu_fwd(
        &self,
        dst: &mut CpuStorage,
        dst_l: &Layout,
        g_storage: &CpuStorage,
        g_layout: &Layout,
    ) -> Result<()> {
        let g = slice_f32(g_storage, g_layout, "adam", "gradient")?;
        let (start, end) = dst_l
            .contiguous_offsets()
            .ok_or_else(|| candle_core::Error::Msg("adam: variable is not contiguous".into()))?;
        let w = match dst {
            CpuStorage::F32(data) => &mut data[start..end],
            _ => candle_core::bail!("adam: variable must be f32"),
        };
        let mut moments = self.moments.lock().unwrap_or_else(|e| e.into_inner());
        let (m, v) = &mut *moments;
        if g.len() != w.len() || m.len() != w.len() {
            candle_core::bail!(
                "adam: gradient of {} values for a variable of {}",
                g.len(),
                w.len()
            );
        }
        let (b1, b2, step_size, eps_hat) = (self.b1, self.b2, self.step_size, self.eps_hat);
        // Large variables (the fused BiLSTM's flat parameters) are split over the workers; each
        // element's update is independent, so the result does not depend on the split.
        w.par_chunks_mut(ADAM_CHUNK)
            .zip(m.par_chunks_mut(ADAM_CHUNK))
            .zip(v.par_chunks_mut(ADAM_CHUNK))
            .zip(g.par_chunks(ADAM_CHUNK))
            .for_each(|(((w, m), v), g)| {
                for k in 0..w.len() {
                    m[k] = b1 * m[k] + (1.0 - b1) * g[k];
                    v[k] = b2 * v[k] + (1.0 - b2) * g[k] * g[k];
                    w[k] -= step_size * m[k] / (v[k].sqrt() + eps_hat);
                }
            });
        Ok(())
    }
}

/// Adam over every variable of a varmap.
pub fn adam_for(varmap: &VarMap, config: AdamConfig) -> Result<Adam> {
    let vars = varmap
        .data()
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .iter()
        .map(|(n, v)| (n.clone(), v.clone()))
        .collect();
    Adam::new(vars, config)
}
