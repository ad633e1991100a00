//! ALFRED's layouts of reachable positions: the `.npy` reader, and the free cells a floor plan
//! gains from its layout. Every file here is written by the test, byte by byte.

use std::path::Path;

use hacr_sim::{
    floor_plans, floor_plans_with_layouts, free_cells_line, layout_cells, layout_file, read_layout,
    replica_world, Cell, LayoutUse,
};

use crate::fixtures::kitchen;
use crate::replay::{kitchen_episode, load, place_task};

/// A `.npy` file of format `version` whose header dict is `dict`, padded as NumPy pads it (the
/// header ends in a newline at a multiple of 64 bytes), followed by `data` as little-endian
/// float64.
fn npy_with(version: u8, dict: &str, data: &[f64]) -> Vec<u8> {
    let prefix = if version == 1 { 10 } else { 12 };
    let mut header = dict.to_string();
    while !(prefix + header.len() + 1).is_multiple_of(64) {
        header.push(' ');
    }
    header.push('\n');
    let mut bytes = b"\x93NUMPY".to_vec();
    bytes.extend([version, 0]);
    if version == 1 {
        bytes.extend((header.len() as u16).to_le_bytes());
    } else {
        bytes.extend((header.len() as u32).to_le_bytes());
    }
    bytes.extend(header.as_bytes());
    bytes.extend(data.iter().flat_map(|v| v.to_le_bytes()));
    bytes
}

/// A version-1 layout of `rows` (x, z) positions, as ALFRED's files are written.
fn npy(rows: &[[f64; 2]]) -> Vec<u8> {
    let dict = format!(
        "{{'descr': '<f8', 'fortran_order': False, 'shape': ({}, 2), }}",
        rows.len()
    );
    npy_with(1, &dict, &rows.concat())
}

/// Writes `bytes` as floor plan 3's layout in a fresh folder and reads it back: the positions,
/// or the error's message, which must name the file, then say `expected`.
fn check(bytes: &[u8], expected: Result<&[[f64; 2]], &str>) {
    let dir = tempfile::tempdir().unwrap();
    let path = layout_file(dir.path(), 3);
    assert!(path.ends_with("FloorPlan3-layout.npy"));
    std::fs::write(&path, bytes).unwrap();
    let read = read_layout(&path).map_err(|e| e.to_string());
    let expected = expected
        .map(<[[f64; 2]]>::to_vec)
        .map_err(|problem| format!("layout {} refused: {problem}", path.display()));
    assert_eq!(read, expected);
}

const ROWS: [[f64; 2]; 3] = [[1.25, -0.5], [0.0, 2.75], [-3.0, 0.25]];

#[test]
fn a_layout_round_trips() {
    check(&npy(&ROWS), Ok(&ROWS));
    check(&npy(&[]), Ok(&[]));
    // Versions 2 and 3 differ from 1 only in a 4-byte header length.
    let dict = "{'descr': '<f8', 'fortran_order': False, 'shape': (3, 2), }";
    check(&npy_with(2, dict, &ROWS.concat()), Ok(&ROWS));
    check(&npy_with(3, dict, &ROWS.concat()), Ok(&ROWS));
    // Key order and quoting are NumPy's choice, not the reader's.
    let reordered = "{\"shape\": (3,2), \"fortran_order\": False, \"descr\": \"<f8\"}";
    check(&npy_with(1, reordered, &ROWS.concat()), Ok(&ROWS));
}

#[test]
fn a_malformed_layout_is_refused_naming_the_file() {
    let data = ROWS.concat();
    let dict = |descr: &str, order: &str, shape: &str| {
        format!("{{'descr': {descr}, 'fortran_order': {order}, 'shape': {shape}, }}")
    };
    let mut bad_magic = npy(&ROWS);
    bad_magic[1] = b'X';
    check(
        &bad_magic,
        Err("bad magic: not a .npy file (no \\x93NUMPY at the start)"),
    );
    check(
        b"\x93NUM",
        Err("bad magic: not a .npy file (no \\x93NUMPY at the start)"),
    );
    let mut version = npy(&ROWS);
    version[6] = 4;
    check(&version, Err("unsupported .npy format version 4.0"));
    check(
        &npy_with(1, &dict("'<f4'", "False", "(3, 2)"), &data),
        Err("unsupported dtype '<f4' (a layout is '<f8', little-endian float64)"),
    );
    check(
        &npy_with(1, &dict("'>f8'", "False", "(3, 2)"), &data),
        Err("unsupported dtype '>f8' (a layout is '<f8', little-endian float64)"),
    );
    check(
        &npy_with(1, &dict("'<f8'", "True", "(3, 2)"), &data),
        Err("fortran_order is True (a layout is C-order)"),
    );
    for shape in ["(6,)", "(2, 3)", "(3, 2, 1)", "(3, x)"] {
        let problem = format!("wrong shape {shape} (a layout is (N, 2))");
        check(
            &npy_with(1, &dict("'<f8'", "False", shape), &data),
            Err(&problem),
        );
    }
    let mut truncated = npy(&ROWS);
    truncated.truncate(truncated.len() - 5);
    check(
        &truncated,
        Err("truncated data: the shape needs 48 bytes, the file has 43"),
    );
    let mut trailing = npy(&ROWS);
    trailing.extend([0; 8]);
    check(
        &trailing,
        Err("trailing data: the shape needs 48 bytes, the file has 56"),
    );
    let no_shape = "{'descr': '<f8', 'fortran_order': False, }";
    check(
        &npy_with(1, no_shape, &data),
        Err("bad header: no 'shape' in the header dict"),
    );
    let mut short_header = npy(&ROWS);
    short_header.truncate(40);
    check(
        &short_header,
        Err("bad header: the file ends inside the header"),
    );
}

#[test]
fn a_missing_layout_file_is_an_io_error_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let path = layout_file(dir.path(), 9);
    let message = read_layout(&path).unwrap_err().to_string();
    assert!(
        message.starts_with(&format!("cannot read layout {}: ", path.display())),
        "{message}"
    );
}

#[test]
fn positions_go_to_the_nearest_cell_of_the_quarter_metre_grid() {
    let noisy = [
        [1.2500000001, -0.7499999],
        [-0.0000001, 0.25],
        [1.25, -0.75],
    ];
    let cells: Vec<(i32, i32)> = layout_cells(&noisy).into_iter().collect();
    assert_eq!(cells, [(0, 1), (5, -3)]);
}

/// Writes `rows` as floor plan 7's layout in `dir`.
fn write_layout(dir: &Path, rows: &[[f64; 2]]) {
    std::fs::write(layout_file(dir, 7), npy(rows)).unwrap();
}

#[test]
fn a_floor_plan_with_a_layout_gains_its_cells() {
    let (_, k) = kitchen();
    let (_root, trajectories) = load(&[kitchen_episode(0, |w| place_task(w, k.apple, k.basin))]);
    let visited = floor_plans(&trajectories)[&7].free.clone();
    assert_eq!(floor_plans(&trajectories)[&7].layout, LayoutUse::NotAsked);

    // The layout holds one visited cell and two cells no expert stood on, one beyond the
    // visited ones' extent; the other visited cells are outside it.
    let &(vx, vz) = visited.iter().next().unwrap();
    let far = (vx - 6, vz);
    let beside = (vx, vz - 1);
    assert!(!visited.contains(&far) && !visited.contains(&beside));
    let at = |(x, z): (i32, i32)| [f64::from(x) * 0.25, f64::from(z) * 0.25];
    let layouts = tempfile::tempdir().unwrap();
    write_layout(
        layouts.path(),
        &[at((vx, vz)), at(far), at(beside), at(far)],
    );
    let plans = floor_plans_with_layouts(&trajectories, layouts.path());
    let plan = &plans[&7];
    let mut union = visited.clone();
    union.extend([far, beside]);
    assert_eq!(plan.free, union);
    let read = LayoutUse::Read {
        positions: 4,
        cells: 3,
        added: 2,
        visited_outside: visited.len() - 1,
    };
    assert_eq!(plan.layout, read);
    assert_eq!(
        free_cells_line(plans.values()),
        format!(
            "free cells: 1 floor plan(s) visited + layout (2 cells added, {} visited cells outside their layouts)",
            visited.len() - 1
        )
    );
    // The replica's grid reaches the added cells and leaves them free.
    let world = replica_world(plan, &trajectories[0]);
    for cell in [far, beside] {
        assert_eq!(world.grid.cell(cell.0, cell.1), Cell::Free, "{cell:?}");
    }
}

#[test]
fn a_floor_plan_without_a_readable_layout_keeps_its_visited_cells_and_says_why() {
    let (_, k) = kitchen();
    let (_root, trajectories) = load(&[kitchen_episode(0, |w| place_task(w, k.apple, k.basin))]);
    let visited = floor_plans(&trajectories)[&7].free.clone();

    let empty = tempfile::tempdir().unwrap();
    let plans = floor_plans_with_layouts(&trajectories, empty.path());
    assert_eq!(
        (&plans[&7].free, &plans[&7].layout),
        (&visited, &LayoutUse::NoFile)
    );
    assert_eq!(
        free_cells_line(plans.values()),
        "free cells: 1 visited only (no layout file: FloorPlan7)"
    );

    let broken = tempfile::tempdir().unwrap();
    std::fs::write(layout_file(broken.path(), 7), b"not a layout").unwrap();
    let plans = floor_plans_with_layouts(&trajectories, broken.path());
    assert_eq!(plans[&7].free, visited);
    let LayoutUse::Refused(why) = &plans[&7].layout else {
        panic!("the broken layout was not refused: {:?}", plans[&7].layout);
    };
    let path = layout_file(broken.path(), 7);
    assert!(why.starts_with(&format!("layout {} refused: bad magic", path.display())));
}
