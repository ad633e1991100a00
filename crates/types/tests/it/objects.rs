//! The object vocabulary and its property tables against alfred-facts.md section 7.

use hacr_types::{object_id_class, ObjectClass, ObjectVocab, N_OBJECT_CLASSES};

fn class(name: &str) -> ObjectClass {
    ObjectClass::from_name(name).unwrap()
}

fn count(pred: impl Fn(ObjectClass) -> bool) -> usize {
    ObjectVocab.classes().filter(|&c| pred(c)).count()
}

#[test]
fn vocabulary_follows_the_detector_order() {
    assert_eq!(ObjectVocab.len(), N_OBJECT_CLASSES);
    assert_eq!(class("AlarmClock").index(), 1);
    assert_eq!(class("WineBottle").index(), 108);
    assert_eq!(class("AppleSliced").index(), 109);
    assert_eq!(class("Faucet").index(), 118);
    assert_eq!(ObjectClass::from_index(0), Some(ObjectClass::BACKGROUND));
    assert_eq!(ObjectClass::from_index(119), None);
    // Not alphabetical: Glassbottle keeps ALFRED's spelling and place.
    assert_eq!(class("Glassbottle").index(), 39);
}

#[test]
fn property_counts_match_alfred() {
    // 36 of the 37 RECEPTACLES are in the vocabulary (PaintingHanger is not).
    assert_eq!(count(|c| c.props().receptacle), 36);
    // The 61 placeable classes of VAL_RECEPTACLE_OBJECTS.
    assert_eq!(count(|c| c.props().pickupable), 61);
    assert_eq!(count(|c| c.props().sliceable), 6);
    assert_eq!(count(|c| c.props().heatable), 12);
    assert_eq!(count(|c| c.props().coolable), 18);
    assert_eq!(count(|c| c.props().cleanable), 25);
}

#[test]
fn receptacle_table_matches_alfred_row_sizes() {
    let accepted = |r: &str| count(|c| class(r).accepts(c));
    for (receptacle, n) in [
        ("CounterTop", 58),
        ("SideTable", 58),
        ("Shelf", 36),
        ("Desk", 31),
        ("Dresser", 30),
        ("Cabinet", 29),
        ("Drawer", 29),
        ("SinkBasin", 27),
        ("Fridge", 19),
        ("Microwave", 14),
        ("Toilet", 12),
        ("Sofa", 11),
        ("Bed", 8),
        ("StoveBurner", 3),
        ("Toaster", 1),
    ] {
        assert_eq!(accepted(receptacle), n, "{receptacle}");
    }
    assert!(class("Microwave").accepts(class("PotatoSliced")));
    assert!(!class("CounterTop").accepts(class("Pillow")));
    assert!(!class("Mug").accepts(class("Apple")));
}

#[test]
fn slices_have_a_base_class() {
    assert_eq!(class("TomatoSliced").base(), class("Tomato"));
    assert_eq!(class("Mug").base(), class("Mug"));
}

#[test]
fn object_id_class_reads_four_and_five_part_ids() {
    assert_eq!(
        object_id_class("AlarmClock|-01.35|+01.24|-00.65"),
        "AlarmClock"
    );
    assert_eq!(object_id_class("Fridge|-00.32|00.00|+03.60"), "Fridge");
    assert_eq!(
        object_id_class("Apple|+01.00|+00.90|-00.20|AppleSliced_3"),
        "AppleSliced"
    );
    assert_eq!(
        object_id_class("Sink|-01.99|+01.14|-00.98|SinkBasin"),
        "SinkBasin"
    );
    assert_eq!(
        ObjectClass::from_object_id("Bathtub|+01.0|+00.2|+00.1|BathtubBasin").unwrap(),
        class("BathtubBasin")
    );
    assert!(ObjectClass::from_object_id("PaintingHanger|+00.10|+01.00|+02.00").is_err());
}
