//! Reusable `f32` buffers for kernels that need large scratch space on every call.
//!
//! A fused BiLSTM training step, for one, needs tens of megabytes of scratch (saved gates, packed
//! panels, gradients). Fresh allocations of that size are served by `mmap`, so every step would
//! pay for page faults and for the kernel zeroing new pages. Buffers taken from this pool go back
//! to it when dropped and are reused by the next step. The pool is one per process, shared by
//! every caller.

use std::ops::{Deref, DerefMut};
use std::sync::Mutex;

/// Buffers kept for reuse; beyond this many, dropped buffers are freed.
const MAX_POOLED: usize = 64;

static POOL: Mutex<Vec<Vec<f32>>> = Mutex::new(Vec::new());

/// A zero-initialised `f32` buffer that returns to the pool when dropped.
pub struct Buf(Vec<f32>);

impl std::fmt::Debug for Buf {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Buf").field("len", &self.0.len()).finish()
    }
}

impl Buf {
    /// A buffer of `len` zeros, reusing a pooled allocation when one is large enough.
    pub fn zeros(len: usize) -> Buf {
        let mut buf = Buf::scratch(len);
        buf.fill(0.0);
        buf
    }

    /// A buffer of `len` floats whose values are whatever its last user left (zeros when it is
    /// fresh), for callers that overwrite every element before reading it.
    pub fn scratch(len: usize) -> Buf {
        let reused = {
            let mut pool = POOL.lock().unwrap_or_else(|e| e.into_inner());
            // The smallest pooled buffer that fits.
            let best = pool
                .iter()
                .enumerate()
                .filter(|(_, v)| v.capacity() >= len)
                .min_by_key(|(_, v)| v.capacity())
                .map(|(i, _)| i);
            best.map(|i| pool.swap_remove(i))
        };
        match reused {
            Some(mut v) => {
                v.truncate(len);
                v.resize(len, 0.0);
                Buf(v)
            }
            None => Buf(vec![0.0; len]),
        }
    }

    /// The buffer as a plain vector (it then no longer returns to the pool).
    pub fn into_vec(mut self) -> Vec<f32> {
        std::mem::take(&mut self.0)
    }
}

impl Deref for Buf {
    type Target = [f32];

    fn deref(&self) -> &[f32] {
        &self.0
    }
}

impl DerefMut for Buf {
    fn deref_mut(&mut self) -> &mut [f32] {
        &mut self.0
    }
}

impl Drop for Buf {
    fn drop(&mut self) {
        let v = std::mem::take(&mut self.0);
        if v.capacity() == 0 {
            return;
        }
        let mut pool = POOL.lock().unwrap_or_else(|e| e.into_inner());
        if pool.len() < MAX_POOLED {
            pool.push(v);
        }
    }
}
