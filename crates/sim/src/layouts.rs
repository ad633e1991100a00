//! ALFRED's layouts: the reachable agent positions of each floor plan (`gen/layouts`,
//! `FloorPlanN-layout.npy`), the positions AI2-THOR's `GetReachablePositions` gave ALFRED's
//! generator on its 0.25 m grid.
//!
//! A layout is a NumPy `.npy` file (format version 1, 2 or 3) holding a C-order little-endian
//! float64 array of shape (N, 2), one (x, z) row in metres per position. [`read_layout`] parses
//! the header itself (magic, version, header length, the header dict's `descr`, `fortran_order`
//! and `shape`) and refuses anything else with a [`LayoutError`] naming the file and what is
//! wrong. [`layout_cells`] puts the positions on the grid with [`Grid::cell_of`]: ALFRED's
//! positions are multiples of 0.25 m (up to float noise), so rounding to the nearest cell is
//! exact, as it is for the trajectories' `init_action`.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use crate::world::Grid;

/// Why a layout file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum LayoutError {
    /// The file could not be read at all.
    #[error("cannot read layout {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the system said.
        source: std::io::Error,
    },
    /// The file was read but is not a layout.
    #[error("layout {} refused: {problem}", path.display())]
    Malformed {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        problem: LayoutProblem,
    },
}

/// What is wrong with a file that is not a layout.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LayoutProblem {
    /// It does not start with `\x93NUMPY`.
    #[error("bad magic: not a .npy file (no \\x93NUMPY at the start)")]
    BadMagic,
    /// A format version other than 1.0, 2.0 or 3.0.
    #[error("unsupported .npy format version {0}.{1}")]
    UnsupportedVersion(u8, u8),
    /// The header ends early, is not text, or lacks a key.
    #[error("bad header: {0}")]
    BadHeader(String),
    /// An element type other than little-endian float64.
    #[error("unsupported dtype {0} (a layout is '<f8', little-endian float64)")]
    UnsupportedDtype(String),
    /// Fortran-order (column-major) data.
    #[error("fortran_order is True (a layout is C-order)")]
    FortranOrder,
    /// A shape other than (N, 2).
    #[error("wrong shape {0} (a layout is (N, 2))")]
    WrongShape(String),
    /// Fewer data bytes than the shape needs.
    #[error("truncated data: the shape needs {expected} bytes, the file has {found}")]
    Truncated {
        /// Bytes the shape needs.
        expected: usize,
        /// Bytes after the header.
        found: usize,
    },
    /// More data bytes than the shape needs.
    #[error("trailing data: the shape needs {expected} bytes, the file has {found}")]
    Trailing {
        /// Bytes the shape needs.
        expected: usize,
        /// Bytes after the header.
        found: usize,
    },
}

/// The layout file of floor plan `scene_num` in the folder `layouts`.
pub fn layout_file(layouts: &Path, scene_num: i64) -> PathBuf {
    layouts.join(format!("FloorPlan{scene_num}-layout.npy"))
}

/// The positions (x, z), metres, of the layout file at `path`.
pub fn read_layout(path: &Path) -> Result<Vec<[f64; 2]>, LayoutError> {
    let bytes = std::fs::read(path).map_err(|source| LayoutError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_layout(&bytes).map_err(|problem| LayoutError::Malformed {
        path: path.to_path_buf(),
        problem,
    })
}

/// The grid cells of layout positions ([`Grid::cell_of`]).
pub fn layout_cells(positions: &[[f64; 2]]) -> BTreeSet<(i32, i32)> {
    positions
        .iter()
        .map(|&[x, z]| Grid::cell_of(x, z))
        .collect()
}

/// The positions held by the bytes of a `.npy` layout.
fn parse_layout(bytes: &[u8]) -> Result<Vec<[f64; 2]>, LayoutProblem> {
    const MAGIC: &[u8] = b"\x93NUMPY";
    if !bytes.starts_with(MAGIC) {
        return Err(LayoutProblem::BadMagic);
    }
    let short = || LayoutProblem::BadHeader("the file ends inside the header".into());
    let version = bytes.get(6..8).ok_or_else(short)?;
    // Version 1 stores the header length in 2 bytes, versions 2 and 3 in 4.
    let (length_bytes, header_start) = match (version[0], version[1]) {
        (1, 0) => (2, 10),
        (2 | 3, 0) => (4, 12),
        (major, minor) => return Err(LayoutProblem::UnsupportedVersion(major, minor)),
    };
    let length = bytes.get(8..8 + length_bytes).ok_or_else(short)?;
    let header_length = length
        .iter()
        .rev()
        .fold(0usize, |n, &b| (n << 8) | usize::from(b));
    let data_start = header_start + header_length;
    let header = bytes.get(header_start..data_start).ok_or_else(short)?;
    let header = std::str::from_utf8(header)
        .map_err(|_| LayoutProblem::BadHeader("the header is not text".into()))?;
    let rows = check_header(header)?;
    let data = &bytes[data_start..];
    let expected = rows * 16;
    let found = data.len();
    if found < expected {
        return Err(LayoutProblem::Truncated { expected, found });
    }
    if found > expected {
        return Err(LayoutProblem::Trailing { expected, found });
    }
    let value = |c: &[u8]| f64::from_le_bytes(c.try_into().expect("8-byte chunk"));
    Ok(data
        .chunks_exact(16)
        .map(|row| [value(&row[..8]), value(&row[8..])])
        .collect())
}

/// The number of rows a layout's header dict announces, once its dtype, order and shape are
/// those of a layout.
fn check_header(header: &str) -> Result<usize, LayoutProblem> {
    let descr = header_value(header, "descr")?;
    if descr.trim_matches(['\'', '"']) != "<f8" {
        return Err(LayoutProblem::UnsupportedDtype(descr.to_string()));
    }
    match header_value(header, "fortran_order")? {
        "False" => {}
        "True" => return Err(LayoutProblem::FortranOrder),
        other => {
            let problem = format!("fortran_order is {other}, neither True nor False");
            return Err(LayoutProblem::BadHeader(problem));
        }
    }
    let shape = header_value(header, "shape")?;
    let wrong = || LayoutProblem::WrongShape(shape.to_string());
    let inner = shape
        .strip_prefix('(')
        .and_then(|s| s.strip_suffix(')'))
        .ok_or_else(wrong)?;
    let dims: Vec<usize> = inner
        .split(',')
        .map(str::trim)
        .filter(|d| !d.is_empty())
        .map(str::parse)
        .collect::<Result<_, _>>()
        .map_err(|_| wrong())?;
    match dims[..] {
        [rows, 2] => Ok(rows),
        _ => Err(wrong()),
    }
}

/// The text of `key`'s value in a header dict (`{'descr': '<f8', 'fortran_order': False,
/// 'shape': (129, 2), }`): a quoted string with its quotes, a parenthesised tuple with its
/// parentheses, or a bare word.
fn header_value<'h>(header: &'h str, key: &str) -> Result<&'h str, LayoutProblem> {
    let missing = || LayoutProblem::BadHeader(format!("no '{key}' in the header dict"));
    let at = [format!("'{key}'"), format!("\"{key}\"")]
        .iter()
        .find_map(|quoted| header.find(quoted.as_str()).map(|i| i + quoted.len()))
        .ok_or_else(missing)?;
    let rest = header[at..].trim_start();
    let rest = rest.strip_prefix(':').ok_or_else(missing)?.trim_start();
    let end = match rest.chars().next() {
        Some(quote @ ('\'' | '"')) => rest[1..].find(quote).map(|i| i + 2),
        Some('(') => rest.find(')').map(|i| i + 1),
        Some(_) => rest.find([',', '}']).or(Some(rest.len())),
        None => None,
    };
    let end = end.ok_or_else(missing)?;
    Ok(rest[..end].trim())
}
