//! The instance choice rule.

use hacr_mask_rcnn_adapter::InstanceChoice;
use hacr_types::{Mask, ObjectClass, ScoredMask};

/// A square instance of `class` at (`row`, `col`) with side 2 in a 20 x 20 frame.
fn square(class: &str, row: usize, col: usize, score: f32) -> ScoredMask {
    let mut mask = Mask::empty(20);
    for r in row..row + 2 {
        for c in col..col + 2 {
            mask.set(r, c, true);
        }
    }
    ScoredMask {
        class: ObjectClass::from_name(class).unwrap(),
        mask,
        score,
    }
}

#[test]
fn a_new_class_takes_the_best_score_and_the_same_class_the_nearest_centroid() {
    let apple = ObjectClass::from_name("Apple").unwrap();
    let mug = ObjectClass::from_name("Mug").unwrap();
    let left = square("Apple", 10, 0, 0.6);
    let right = square("Apple", 10, 16, 0.9);
    let middle_left = square("Apple", 10, 6, 0.5);
    let mut rule = InstanceChoice::new(0.0);
    // The first choice of an invocation: the highest score, whatever its place.
    let first = rule.choose(apple, &[left.clone(), right.clone()]);
    assert_eq!(first, Some(right.mask.clone()));
    // Again an apple: the instance nearest the previous one, not the best scored.
    let instances = [
        left.clone(),
        middle_left.clone(),
        square("Apple", 10, 14, 0.1),
    ];
    assert_eq!(
        rule.choose(apple, &instances),
        Some(instances[2].mask.clone())
    );
    // Another class resets to the best score; other classes' instances are never chosen.
    let cup = square("Mug", 0, 0, 0.3);
    assert_eq!(
        rule.choose(mug, &[left.clone(), cup.clone()]),
        Some(cup.mask.clone())
    );
    assert_eq!(rule.choose(mug, std::slice::from_ref(&left)), None);
    // After a reset the same class counts as new.
    rule.reset();
    assert_eq!(
        rule.choose(apple, &[left.clone(), middle_left.clone()]),
        Some(left.mask.clone())
    );
}

#[test]
fn a_minimum_score_turns_weak_instances_into_no_instance() {
    let apple = ObjectClass::from_name("Apple").unwrap();
    let mut rule = InstanceChoice::new(0.5);
    assert_eq!(rule.choose(apple, &[square("Apple", 0, 0, 0.4)]), None);
    let strong = square("Apple", 4, 4, 0.7);
    assert_eq!(
        rule.choose(apple, &[square("Apple", 0, 0, 0.4), strong.clone()]),
        Some(strong.mask)
    );
    // An empty mask is never a choice.
    let empty = ScoredMask {
        class: apple,
        mask: Mask::empty(20),
        score: 1.0,
    };
    rule.reset();
    assert_eq!(rule.choose(apple, &[empty]), None);
}
