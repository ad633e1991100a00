//! The shared object vocabulary: ALFRED's 108 `OBJECTS`, 10 extra detector classes and the
//! background, with each class's properties and ALFRED's receptacle table.
//!
//! Index order follows the MOCA / MCR-Agent detector vocabulary (alfred-facts.md §7.6):
//! 0 = background, 1..=108 = `OBJECTS` in `gen/constants.py` order, 109..=118 = extras.

use std::collections::HashMap;
use std::sync::OnceLock;

use serde::{Deserialize, Serialize};

use crate::TypesError;

/// Number of classes in [`ObjectVocab`], background included.
pub const N_OBJECT_CLASSES: usize = 119;

const NAMES: [&str; N_OBJECT_CLASSES] = [
    "<<background>>",
    "AlarmClock",
    "Apple",
    "ArmChair",
    "BaseballBat",
    "BasketBall",
    "Bathtub",
    "BathtubBasin",
    "Bed",
    "Blinds",
    "Book",
    "Boots",
    "Bowl",
    "Box",
    "Bread",
    "ButterKnife",
    "Cabinet",
    "Candle",
    "Cart",
    "CD",
    "CellPhone",
    "Chair",
    "Cloth",
    "CoffeeMachine",
    "CounterTop",
    "CreditCard",
    "Cup",
    "Curtains",
    "Desk",
    "DeskLamp",
    "DishSponge",
    "Drawer",
    "Dresser",
    "Egg",
    "FloorLamp",
    "Footstool",
    "Fork",
    "Fridge",
    "GarbageCan",
    "Glassbottle",
    "HandTowel",
    "HandTowelHolder",
    "HousePlant",
    "Kettle",
    "KeyChain",
    "Knife",
    "Ladle",
    "Laptop",
    "LaundryHamper",
    "LaundryHamperLid",
    "Lettuce",
    "LightSwitch",
    "Microwave",
    "Mirror",
    "Mug",
    "Newspaper",
    "Ottoman",
    "Painting",
    "Pan",
    "PaperTowel",
    "PaperTowelRoll",
    "Pen",
    "Pencil",
    "PepperShaker",
    "Pillow",
    "Plate",
    "Plunger",
    "Poster",
    "Pot",
    "Potato",
    "RemoteControl",
    "Safe",
    "SaltShaker",
    "ScrubBrush",
    "Shelf",
    "ShowerDoor",
    "ShowerGlass",
    "Sink",
    "SinkBasin",
    "SoapBar",
    "SoapBottle",
    "Sofa",
    "Spatula",
    "Spoon",
    "SprayBottle",
    "Statue",
    "StoveBurner",
    "StoveKnob",
    "DiningTable",
    "CoffeeTable",
    "SideTable",
    "TeddyBear",
    "Television",
    "TennisRacket",
    "TissueBox",
    "Toaster",
    "Toilet",
    "ToiletPaper",
    "ToiletPaperHanger",
    "ToiletPaperRoll",
    "Tomato",
    "Towel",
    "TowelHolder",
    "TVStand",
    "Vase",
    "Watch",
    "WateringCan",
    "Window",
    "WineBottle",
    // Extras of the detector vocabulary.
    "AppleSliced",
    "ShowerCurtain",
    "TomatoSliced",
    "LettuceSliced",
    "Lamp",
    "ShowerHead",
    "EggCracked",
    "BreadSliced",
    "PotatoSliced",
    "Faucet",
];

// alfred-facts.md §7.2; `PaintingHanger` is a receptacle outside the vocabulary.
const RECEPTACLES: &str = "ArmChair BathtubBasin Bed Bowl Box Cabinet Cart CoffeeMachine \
    CoffeeTable CounterTop Cup Desk DiningTable Drawer Dresser Fridge GarbageCan HandTowelHolder \
    LaundryHamper Microwave Mug Ottoman Pan Plate Pot Safe Shelf SideTable SinkBasin Sofa \
    StoveBurner TVStand Toaster Toilet ToiletPaperHanger TowelHolder";
// The six openable classes of §7.2, plus Laptop: AI2-THOR's laptops open and close, and ALFRED's
// expert closes one before picking it up.
const OPENABLE: &str = "Fridge Cabinet Microwave Drawer Safe Box Laptop";
// The toggle targets that occur in the data (§7.3).
const TOGGLEABLE: &str = "DeskLamp FloorLamp Microwave Faucet";
const SLICEABLE: &str = "Apple Bread Egg Lettuce Potato Tomato";
const HEATABLE: &str = "Apple AppleSliced Bread BreadSliced Cup Egg Mug Plate Potato PotatoSliced \
    Tomato TomatoSliced";
const COOLABLE_EXTRA: &str = "Bowl Lettuce LettuceSliced Pan Pot WineBottle";
const CLEANABLE: &str = "Apple AppleSliced Bowl ButterKnife Cloth Cup DishSponge Egg Fork Kettle \
    Knife Ladle Lettuce LettuceSliced Mug Pan Plate Pot Potato PotatoSliced SoapBar Spatula Spoon \
    Tomato TomatoSliced";

/// The movable receptacles (containers that are also pickupable).
pub const MOVABLE_RECEPTACLES: [&str; 7] = ["Bowl", "Box", "Cup", "Mug", "Plate", "Pan", "Pot"];

const TABLE_EXCEPT: &str = "Pillow Plunger Towel";
const SHELF: &str = "AlarmClock Book Bowl Box CD Candle CellPhone Cloth CreditCard Cup DishSponge \
    Glassbottle HandTowel Kettle KeyChain Mug Newspaper PaperTowel Pen Pencil PepperShaker Plate Pot \
    RemoteControl SaltShaker SoapBar SoapBottle SprayBottle Statue TissueBox ToiletPaper \
    ToiletPaperRoll Vase Watch WateringCan WineBottle";
const DESK: &str = "AlarmClock BasketBall Book Bowl Box CD Candle CellPhone Cloth CreditCard Cup \
    Glassbottle KeyChain Laptop Mug Newspaper Pen Pencil Plate RemoteControl SoapBottle SprayBottle \
    Statue TennisRacket TissueBox ToiletPaper ToiletPaperRoll Vase Watch WateringCan WineBottle";
const PLATE: &str = "AlarmClock Apple AppleSliced Book ButterKnife CD Candle CellPhone Cloth \
    CreditCard DishSponge Egg Fork Glassbottle KeyChain Knife Ladle Lettuce LettuceSliced Mug \
    PaperTowel Pen Pencil Potato PotatoSliced Spatula Spoon TissueBox Tomato TomatoSliced Watch";
const CABINET: &str = "Book Bowl Box CD Candle Cloth Cup DishSponge Glassbottle HandTowel Kettle \
    Ladle Mug Newspaper Pan PepperShaker Plate Plunger Pot SaltShaker SoapBar SoapBottle SprayBottle \
    TissueBox ToiletPaper ToiletPaperRoll Vase WateringCan WineBottle";
const DRAWER: &str = "Book ButterKnife CD Candle CellPhone Cloth CreditCard DishSponge Fork \
    HandTowel KeyChain Knife Ladle Newspaper Pen Pencil PepperShaker RemoteControl SaltShaker \
    SoapBar SoapBottle Spatula Spoon SprayBottle TissueBox ToiletPaper ToiletPaperRoll Watch \
    WateringCan";
const BOWL: &str = "Apple AppleSliced ButterKnife CD Candle CellPhone Cloth CreditCard DishSponge \
    Egg Fork KeyChain Knife Ladle Lettuce LettuceSliced Mug PaperTowel Pen Pencil Potato \
    PotatoSliced RemoteControl Spatula Spoon Tomato TomatoSliced Watch";
const SINK_BASIN: &str = "Apple AppleSliced Bowl ButterKnife Cloth Cup DishSponge Egg Fork \
    Glassbottle HandTowel Kettle Knife Ladle Lettuce LettuceSliced Mug Pan Plate Pot Potato \
    PotatoSliced SoapBar Spatula Spoon Tomato TomatoSliced";
const GARBAGE_CAN: &str = "Apple AppleSliced Bread BreadSliced CD Cloth DishSponge Egg HandTowel \
    Lettuce LettuceSliced Newspaper PaperTowel Pen Pencil Potato PotatoSliced SoapBar SoapBottle \
    SprayBottle TissueBox ToiletPaper ToiletPaperRoll Tomato TomatoSliced WineBottle";
const FRIDGE: &str = "Apple AppleSliced Bowl Bread BreadSliced Cup Egg Glassbottle Lettuce \
    LettuceSliced Mug Pan Plate Pot Potato PotatoSliced Tomato TomatoSliced WineBottle";
const BOX: &str = "AlarmClock Book CD Candle CellPhone Cloth CreditCard DishSponge Glassbottle \
    KeyChain Mug PaperTowel Pen Pencil RemoteControl Statue TissueBox Vase Watch";
const PAN_POT: &str = "Apple AppleSliced ButterKnife DishSponge Egg Fork Knife Ladle Lettuce \
    LettuceSliced Potato PotatoSliced Spatula Spoon Tomato TomatoSliced";
const CART: &str = "Candle Cloth DishSponge HandTowel Mug PaperTowel Plunger SoapBar SoapBottle \
    SprayBottle Statue TissueBox ToiletPaper ToiletPaperRoll Vase";
const MICROWAVE: &str = "Apple AppleSliced Bowl Bread BreadSliced Cup Egg Glassbottle Mug Plate \
    Potato PotatoSliced Tomato TomatoSliced";
const TOILET: &str = "Candle Cloth DishSponge HandTowel Newspaper PaperTowel SoapBar SoapBottle \
    SprayBottle TissueBox ToiletPaper ToiletPaperRoll";
const SEATS: &str = "BasketBall Book Box CellPhone Cloth CreditCard KeyChain Laptop Newspaper \
    Pillow RemoteControl";
const BED: &str = "BaseballBat BasketBall Book CellPhone Laptop Newspaper Pillow TennisRacket";
const MUG: &str = "ButterKnife Fork KeyChain Knife Pen Pencil Spoon Watch";
const SAFE: &str = "CD CellPhone CreditCard KeyChain Statue Vase Watch";
const BATHTUB_BASIN: &str = "Cloth DishSponge HandTowel SoapBar";
const STOVE_BURNER: &str = "Kettle Pan Pot";
const CUP: &str = "ButterKnife Fork Spoon";
const TOILET_PAPER_HANGER: &str = "ToiletPaper ToiletPaperRoll";

/// An object class: an index into [`ObjectVocab`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct ObjectClass(u16);

/// ALFRED's properties of a class (alfred-facts.md §7.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct ObjectProps {
    /// Can be picked up: every class that some receptacle accepts (the 61 placeables).
    pub pickupable: bool,
    /// Other objects can be put in or on it.
    pub receptacle: bool,
    /// Opens and closes.
    pub openable: bool,
    /// Turns on and off.
    pub toggleable: bool,
    /// Can be cut into slices with a knife.
    pub sliceable: bool,
    /// Counts as heated after a microwave run.
    pub heatable: bool,
    /// Counts as cooled after the fridge closes on it.
    pub coolable: bool,
    /// Counts as cleaned under a running faucet.
    pub cleanable: bool,
}

impl ObjectProps {
    /// ALFRED's interactability test of the mask rule: any of these properties.
    pub fn interactable(&self) -> bool {
        self.pickupable || self.receptacle || self.openable || self.toggleable || self.sliceable
    }
}

struct Tables {
    by_name: HashMap<&'static str, ObjectClass>,
    props: Vec<ObjectProps>,
    accepts: Vec<Vec<bool>>,
}

fn words(list: &'static str) -> impl Iterator<Item = &'static str> {
    list.split_whitespace()
}

/// ALFRED's receptacle table row by row: receptacles and the classes they accept (one list
/// shared by the receptacles of a row). The dresser and the four tables are derived in
/// [`accepts_table`].
const ACCEPTS: [(&[&str], &str); 28] = [
    (&["Shelf"], SHELF),
    (&["Desk"], DESK),
    (&["Plate"], PLATE),
    (&["Cabinet"], CABINET),
    (&["Drawer"], DRAWER),
    (&["Bowl"], BOWL),
    (&["SinkBasin"], SINK_BASIN),
    (&["GarbageCan"], GARBAGE_CAN),
    (&["Fridge"], FRIDGE),
    (&["Box"], BOX),
    (&["Pan", "Pot"], PAN_POT),
    (&["Cart"], CART),
    (&["Microwave"], MICROWAVE),
    (&["Toilet"], TOILET),
    (&["ArmChair", "Ottoman", "Sofa"], SEATS),
    (&["Bed"], BED),
    (&["Mug"], MUG),
    (&["Safe"], SAFE),
    (&["BathtubBasin"], BATHTUB_BASIN),
    (&["StoveBurner"], STOVE_BURNER),
    (&["Cup"], CUP),
    (&["ToiletPaperHanger"], TOILET_PAPER_HANGER),
    (&["CoffeeMachine"], "Mug"),
    (&["LaundryHamper"], "Cloth"),
    (&["TowelHolder"], "Towel"),
    (&["HandTowelHolder"], "HandTowel"),
    (&["TVStand"], "TissueBox"),
    (&["Toaster"], "BreadSliced"),
];

fn tables() -> &'static Tables {
    static TABLES: OnceLock<Tables> = OnceLock::new();
    TABLES.get_or_init(|| {
        let by_name: HashMap<&'static str, ObjectClass> = NAMES
            .iter()
            .enumerate()
            .map(|(i, &n)| (n, ObjectClass(i as u16)))
            .collect();
        let accepts = accepts_table(&by_name);
        let props = class_props(&by_name, &accepts);
        Tables {
            by_name,
            props,
            accepts,
        }
    })
}

/// The vocabulary index of a class the tables name; a name outside the vocabulary is a bug of
/// the tables.
fn table_index(by_name: &HashMap<&'static str, ObjectClass>, name: &str) -> usize {
    by_name
        .get(name)
        .map(|c| c.0 as usize)
        .unwrap_or_else(|| panic!("object table names {name:?}, which is not in the vocabulary"))
}

/// The vocabulary indices of the classes of a space-separated list.
fn table_list(by_name: &HashMap<&'static str, ObjectClass>, list: &'static str) -> Vec<usize> {
    words(list).map(|w| table_index(by_name, w)).collect()
}

/// `accepts[r][a]`: whether receptacle `r` accepts class `a`.
fn accepts_table(by_name: &HashMap<&'static str, ObjectClass>) -> Vec<Vec<bool>> {
    let idx = |name: &str| table_index(by_name, name);
    let mut accepts = vec![vec![false; N_OBJECT_CLASSES]; N_OBJECT_CLASSES];
    let mut allow = |receptacles: &[&str], accepted: Vec<usize>| {
        for r in receptacles {
            for &a in &accepted {
                accepts[idx(r)][a] = true;
            }
        }
    };
    for (receptacles, accepted) in ACCEPTS {
        allow(receptacles, table_list(by_name, accepted));
    }
    allow(
        &["Dresser"],
        words(DESK)
            .filter(|&w| w != "SoapBottle")
            .map(idx)
            .collect(),
    );
    // The four tables take every placeable class but three (filled here, once the placeable
    // set is known from the other rows).
    let placeable = placeable_classes(&accepts);
    let except: Vec<usize> = table_list(by_name, TABLE_EXCEPT);
    for table in ["CounterTop", "DiningTable", "CoffeeTable", "SideTable"] {
        for a in 0..N_OBJECT_CLASSES {
            accepts[idx(table)][a] = placeable[a] && !except.contains(&a);
        }
    }
    accepts
}

/// Whether each class is accepted by some receptacle of `accepts`.
fn placeable_classes(accepts: &[Vec<bool>]) -> [bool; N_OBJECT_CLASSES] {
    let mut placeable = [false; N_OBJECT_CLASSES];
    for row in accepts {
        for (a, &ok) in row.iter().enumerate() {
            placeable[a] |= ok;
        }
    }
    placeable
}

/// The properties of every class: pickupable when some receptacle takes it, the rest from the
/// property lists.
fn class_props(
    by_name: &HashMap<&'static str, ObjectClass>,
    accepts: &[Vec<bool>],
) -> Vec<ObjectProps> {
    let list = |s: &'static str| table_list(by_name, s);
    let placeable = placeable_classes(accepts);
    let mut props = vec![ObjectProps::default(); N_OBJECT_CLASSES];
    for (a, p) in props.iter_mut().enumerate() {
        p.pickupable = placeable[a];
    }
    for i in list(RECEPTACLES) {
        props[i].receptacle = true;
    }
    for i in list(OPENABLE) {
        props[i].openable = true;
    }
    for i in list(TOGGLEABLE) {
        props[i].toggleable = true;
    }
    for i in list(SLICEABLE) {
        props[i].sliceable = true;
    }
    for i in list(HEATABLE) {
        props[i].heatable = true;
        props[i].coolable = true;
    }
    for i in list(COOLABLE_EXTRA) {
        props[i].coolable = true;
    }
    for i in list(CLEANABLE) {
        props[i].cleanable = true;
    }
    props
}

impl ObjectClass {
    /// Index 0: no object.
    pub const BACKGROUND: ObjectClass = ObjectClass(0);

    /// The class of a vocabulary index.
    pub fn from_index(index: usize) -> Option<ObjectClass> {
        (index < N_OBJECT_CLASSES).then_some(ObjectClass(index as u16))
    }

    /// The class of an exact (case-sensitive) ALFRED class name such as `SinkBasin`.
    pub fn from_name(name: &str) -> Result<ObjectClass, TypesError> {
        tables()
            .by_name
            .get(name)
            .copied()
            .ok_or_else(|| TypesError::UnknownName {
                vocabulary: "object class",
                name: name.to_string(),
            })
    }

    /// The class of the object an ALFRED objectId names (see [`object_id_class`]).
    pub fn from_object_id(object_id: &str) -> Result<ObjectClass, TypesError> {
        ObjectClass::from_name(object_id_class(object_id))
    }

    /// The vocabulary index.
    pub fn index(self) -> usize {
        self.0 as usize
    }

    /// The ALFRED class name.
    pub fn name(self) -> &'static str {
        NAMES[self.index()]
    }

    /// The class's properties.
    pub fn props(self) -> ObjectProps {
        tables().props[self.index()]
    }

    /// Whether ALFRED's `VAL_RECEPTACLE_OBJECTS` lets `object` be placed in or on `self`.
    pub fn accepts(self, object: ObjectClass) -> bool {
        tables().accepts[self.index()][object.index()]
    }

    /// The unsliced class of a slice (`AppleSliced` gives `Apple`); other classes map to themselves.
    pub fn base(self) -> ObjectClass {
        match self.name().strip_suffix("Sliced") {
            Some(base) => ObjectClass::from_name(base).unwrap_or(self),
            None => self,
        }
    }
}

/// The 119-class object vocabulary shared by the OEM, the master policy, the interaction
/// policies and the detector, so a class id means the same thing end to end.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ObjectVocab;

impl ObjectVocab {
    /// Number of classes, background included.
    pub fn len(self) -> usize {
        N_OBJECT_CLASSES
    }

    /// Always false: the vocabulary is fixed.
    pub fn is_empty(self) -> bool {
        false
    }

    /// Every class in index order.
    pub fn classes(self) -> impl Iterator<Item = ObjectClass> {
        (0..N_OBJECT_CLASSES).map(|i| ObjectClass(i as u16))
    }

    /// Every class name in index order.
    pub fn names(self) -> &'static [&'static str] {
        &NAMES
    }
}

/// The class named by an ALFRED objectId (alfred-facts.md §6): field 0 of a 4-part id such as
/// `Mug|+00.10|+00.90|-01.20`, or field 4 without its `_N` suffix for a 5-part id such as
/// `Apple|...|AppleSliced_1` or `Sink|...|SinkBasin`. Unlike ALFRED's `object_id_to_name`, this
/// gives `SinkBasin`, not `Sink`, which is the object actually interacted with.
pub fn object_id_class(object_id: &str) -> &str {
    let mut fields = object_id.split('|');
    let first = fields.next().unwrap_or("");
    match fields.nth(3) {
        Some(sub) => match sub.rsplit_once('_') {
            Some((class, suffix)) if suffix.chars().all(|c| c.is_ascii_digit()) => class,
            _ => sub,
        },
        None => first,
    }
}
