//! The navigation error, shared by every `nav` submodule.

use super::Cell;
use core::fmt;

/// Why a navigation step could not be taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum NavError {
    /// A map is wider or taller than the grid type's capacity.
    GridTooLarge {
        /// Width asked for.
        width: usize,
        /// Height asked for.
        height: usize,
        /// The type's widest map.
        max_width: usize,
        /// The type's tallest map.
        max_height: usize,
    },
    /// A map has zero width or height.
    EmptyGrid,
    /// Cell codes or rows do not match the map's size.
    CodesLength {
        /// Cells required (or the row width, for a ragged row).
        expected: usize,
        /// Cells given.
        found: usize,
    },
    /// A cell code is not 0 (Unknown), 1 (Free) or 2 (Blocked), or a map character is not
    /// `?`, `.` or `#`.
    BadCellCode {
        /// Row-major index of the cell.
        index: usize,
        /// The code or character found.
        code: u8,
    },
    /// A cell lies outside the map.
    OutOfBounds {
        /// The cell.
        cell: Cell,
    },
    /// Two grids that must describe the same map differ in size.
    SizeMismatch,
    /// A heading or cone half-angle is NaN or infinite, or the half-angle is negative.
    BadAngle,
    /// The start of a plan is not passable.
    StartBlocked {
        /// The start cell.
        cell: Cell,
    },
    /// The goal of a plan is not passable.
    GoalBlocked {
        /// The goal cell.
        cell: Cell,
    },
    /// No path joins start and goal.
    Unreachable,
    /// The planner's open set overflowed its capacity.
    OpenSetFull {
        /// The open set's capacity.
        capacity: usize,
    },
    /// A path buffer is too short for the path.
    PathBufferTooSmall {
        /// Cells required.
        needed: usize,
        /// Cells given.
        found: usize,
    },
    /// More frontier clusters than the output list holds.
    TooManyFrontiers {
        /// The list's capacity.
        max: usize,
    },
    /// The belief map has no free cell.
    NoFreeCell,
    /// Frontiers exist but none can be reached.
    NoReachableFrontier {
        /// Frontiers found.
        frontiers: usize,
    },
    /// The embedding table is empty, has zero dimension, or is not a whole number of rows.
    EmbeddingShape {
        /// Values given.
        len: usize,
        /// The row width.
        dim: usize,
    },
    /// An embedding value is NaN or infinite.
    NonFiniteEmbedding {
        /// Row (class id).
        class: usize,
        /// Component.
        component: usize,
    },
    /// An embedding row has zero (or non-finite) norm, so its cosine similarity is undefined.
    DegenerateEmbedding {
        /// Row (class id).
        class: usize,
    },
    /// A class id with no row in the embedding table.
    UnknownClass {
        /// The class id.
        class: u16,
        /// Rows in the table.
        classes: usize,
    },
    /// The fraction of a plan to execute (`beta`) is not in `(0, 1]`.
    BetaOutOfRange,
    /// The visited flags do not match the object list.
    VisitedLength {
        /// Objects given.
        expected: usize,
        /// Flags given.
        found: usize,
    },
    /// More objects than a record can index (`u16`).
    TooManyObjects {
        /// Objects given.
        found: usize,
    },
    /// The query object is visible but no path reaches it.
    UnreachableQuery,
    /// No candidate object and no reachable frontier: nothing left to go to.
    NoTarget,
}

impl fmt::Display for NavError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            NavError::GridTooLarge { width, height, max_width, max_height } => write!(
                f,
                "map of {width}x{height} cells exceeds the grid capacity of {max_width}x{max_height}"
            ),
            NavError::EmptyGrid => write!(f, "map has zero width or height"),
            NavError::CodesLength { expected, found } => {
                write!(f, "map has {found} cells, expected {expected}")
            }
            NavError::BadCellCode { index, code } => {
                write!(f, "cell {index} has code {code}: expected 0, 1, 2 or one of '?', '.', '#'")
            }
            NavError::OutOfBounds { cell } => {
                write!(f, "cell ({}, {}) lies outside the map", cell.x, cell.y)
            }
            NavError::SizeMismatch => write!(f, "ground-truth and belief maps differ in size"),
            NavError::BadAngle => {
                write!(f, "heading or half-angle is not finite, or the half-angle is negative")
            }
            NavError::StartBlocked { cell } => {
                write!(f, "start ({}, {}) is not passable", cell.x, cell.y)
            }
            NavError::GoalBlocked { cell } => {
                write!(f, "goal ({}, {}) is not passable", cell.x, cell.y)
            }
            NavError::Unreachable => write!(f, "no path joins start and goal"),
            NavError::OpenSetFull { capacity } => {
                write!(f, "planner open set overflowed its {capacity} entries")
            }
            NavError::PathBufferTooSmall { needed, found } => {
                write!(f, "path buffer has {found} cells, the path needs {needed}")
            }
            NavError::TooManyFrontiers { max } => {
                write!(f, "more than {max} frontier clusters")
            }
            NavError::NoFreeCell => write!(f, "the map has no free cell"),
            NavError::NoReachableFrontier { frontiers } => {
                write!(f, "none of the {frontiers} frontiers is reachable")
            }
            NavError::EmbeddingShape { len, dim } => {
                write!(f, "embedding table of {len} values is not a whole number of rows of {dim}")
            }
            NavError::NonFiniteEmbedding { class, component } => {
                write!(f, "embedding of class {class}, component {component} is NaN or infinite")
            }
            NavError::DegenerateEmbedding { class } => {
                write!(f, "embedding of class {class} has zero or non-finite norm")
            }
            NavError::UnknownClass { class, classes } => {
                write!(f, "class {class} has no embedding (the table has {classes} rows)")
            }
            NavError::BetaOutOfRange => write!(f, "beta must lie in (0, 1]"),
            NavError::VisitedLength { expected, found } => {
                write!(f, "{found} visited flags for {expected} objects")
            }
            NavError::TooManyObjects { found } => {
                write!(f, "{found} objects, at most {}", u16::MAX)
            }
            NavError::UnreachableQuery => write!(f, "the query object is visible but unreachable"),
            NavError::NoTarget => {
                write!(f, "no candidate object and no reachable frontier")
            }
        }
    }
}

impl core::error::Error for NavError {}
