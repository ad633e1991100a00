//! Obstruction evasion (FPP and MOCA's rule, which HACR keeps beside the loop escape module):
//! when the view barely changed over the last step, the agent is taken to be blocked and the
//! best-ranked action other than the one it just took is substituted.

/// When the distance between the latest observation and the one before is below `threshold`,
/// the best action of `ranked` (best first) other than `previous`; `None` when the view changed
/// enough, when there is no previous action, or when `ranked` offers nothing else.
///
/// ```
/// use hacr_loop_escape::evade_obstruction;
///
/// let ranked = ["MoveAhead", "RotateLeft", "RotateRight"];
/// // Blocked after a MoveAhead: the next best action instead.
/// assert_eq!(evade_obstruction(0.2, 1.0, Some("MoveAhead"), &ranked), Some("RotateLeft"));
/// // The view changed: no override.
/// assert_eq!(evade_obstruction(3.0, 1.0, Some("MoveAhead"), &ranked), None);
/// ```
pub fn evade_obstruction<A: PartialEq + Copy>(
    distance: f64,
    threshold: f64,
    previous: Option<A>,
    ranked: &[A],
) -> Option<A> {
    let previous = previous?;
    if distance >= threshold {
        return None;
    }
    ranked.iter().copied().find(|&a| a != previous)
}
