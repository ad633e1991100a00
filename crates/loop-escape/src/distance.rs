//! The [`ObservationDistance`] trait and its Euclidean implementations for float vectors.

/// A distance between two observations of the same type, used by
/// [`Similarity::Distance`](crate::Similarity::Distance).
///
/// Two observations count as the same when `a.distance(&b) <= tolerance`. A `NaN` distance never
/// counts as the same. The distance need not be a metric, but it should be symmetric and
/// non-negative, and `a.distance(&a)` should be `0.0`.
///
/// The float slice, array and vector implementations are the Euclidean (L2) distance, computed
/// in `f64`. Vectors of different lengths are infinitely far apart.
///
/// ```
/// use hacr_loop_escape::ObservationDistance;
///
/// let a = vec![0.0_f32, 3.0];
/// let b = vec![4.0_f32, 0.0];
/// assert_eq!(a.distance(&b), 5.0);
/// assert_eq!(a.distance(&vec![0.0_f32]), f64::INFINITY);
/// ```
pub trait ObservationDistance {
    /// The distance from `self` to `other`.
    fn distance(&self, other: &Self) -> f64;
}

/// The Euclidean distance between two equally long float sequences, or infinity otherwise.
fn l2<T: Copy + Into<f64>>(a: &[T], b: &[T]) -> f64 {
    if a.len() != b.len() {
        return f64::INFINITY;
    }
    a.iter()
        .zip(b)
        .map(|(&x, &y)| {
            let d = x.into() - y.into();
            d * d
        })
        .sum::<f64>()
        .sqrt()
}

/// Implements the L2 distance for slices, arrays, vectors and boxed slices of one float type.
macro_rules! impl_l2 {
    ($float:ty) => {
        impl ObservationDistance for [$float] {
            fn distance(&self, other: &Self) -> f64 {
                l2(self, other)
            }
        }

        impl<const N: usize> ObservationDistance for [$float; N] {
            fn distance(&self, other: &Self) -> f64 {
                l2(self, other)
            }
        }

        impl ObservationDistance for Vec<$float> {
            fn distance(&self, other: &Self) -> f64 {
                l2(self, other)
            }
        }

        impl ObservationDistance for Box<[$float]> {
            fn distance(&self, other: &Self) -> f64 {
                l2(self, other)
            }
        }
    };
}

impl_l2!(f32);
impl_l2!(f64);
