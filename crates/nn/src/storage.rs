//! `f32` slices of candle's CPU storage, without copying, for custom ops and optimizers that
//! work on raw buffers. Each check names the operation and the operand that failed it.

use candle_core::{CpuStorage, Layout, Result, Storage, Tensor};

/// The `f32` elements of a contiguous `layout` over `storage`. Fails, naming `op` and `name`,
/// when the storage holds another dtype or the layout is not contiguous.
pub fn slice_f32<'a>(
    storage: &'a CpuStorage,
    layout: &Layout,
    op: &str,
    name: &str,
) -> Result<&'a [f32]> {
    let data = match storage {
        CpuStorage::F32(data) => data.as_slice(),
        _ => candle_core::bail!("{op}: {name} must be f32"),
    };
    match layout.contiguous_offsets() {
        Some((start, end)) => Ok(&data[start..end]),
        None => candle_core::bail!("{op}: {name} must be contiguous"),
    }
}

/// Runs `f` on the contiguous `f32` contents of a CPU tensor without copying them (a tensor that
/// is not contiguous is made so first). Fails, naming `op` and `name`, for a tensor of another
/// dtype or on another device.
pub fn with_f32<R>(
    tensor: &Tensor,
    op: &str,
    name: &str,
    f: impl FnOnce(&[f32]) -> Result<R>,
) -> Result<R> {
    let tensor = tensor.contiguous()?;
    let (storage, layout) = tensor.storage_and_layout();
    match &*storage {
        Storage::Cpu(cpu) => f(slice_f32(cpu, layout, op, name)?),
        _ => candle_core::bail!("{op}: {name} must be on the CPU"),
    }
}

#[cfg(test)]
mod tests {
    use candle_core::{DType, Device, Tensor};

    use super::with_f32;

    /// Reads `tensor` as the op "op" and its operand "input": the values, or the error message's
    /// start (candle may append a backtrace).
    fn check(tensor: &Tensor, expected: Result<Vec<f32>, &str>) {
        let got = with_f32(tensor, "op", "input", |x| Ok(x.to_vec()));
        match (got, expected) {
            (Ok(got), Ok(want)) => assert_eq!(got, want),
            (Err(got), Err(want)) => assert!(got.to_string().starts_with(want), "{got}"),
            (got, want) => panic!("got {got:?}, want {want:?}"),
        }
    }

    #[test]
    fn a_contiguous_f32_tensor_is_read_in_place() {
        let t = Tensor::new(&[[1f32, 2.0], [3.0, 4.0]], &Device::Cpu).unwrap();
        check(&t, Ok(vec![1.0, 2.0, 3.0, 4.0]));
        // A narrowed view starts at its own offset.
        check(&t.narrow(0, 1, 1).unwrap(), Ok(vec![3.0, 4.0]));
    }

    #[test]
    fn a_transposed_tensor_is_read_in_its_logical_order() {
        let t = Tensor::new(&[[1f32, 2.0], [3.0, 4.0]], &Device::Cpu).unwrap();
        check(&t.t().unwrap(), Ok(vec![1.0, 3.0, 2.0, 4.0]));
    }

    #[test]
    fn another_dtype_is_refused_naming_the_op_and_operand() {
        let t = Tensor::zeros(3, DType::F64, &Device::Cpu).unwrap();
        check(&t, Err("op: input must be f32"));
    }
}
