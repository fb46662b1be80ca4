//! Fast zone lookup: a uniform grid over the zones' bounding box, each cell listing the zones
//! whose bounding box touches it, in lookup order; a point tests only its cell's polygons.

use geo::{BoundingRect, Contains, Coord};

use super::{Zone, ZoneId};

/// Edge of a grid cell in m.
const CELL_M: f64 = 2.0;

/// The grid of candidate zones.
#[derive(Debug, Clone, Default)]
pub struct ZoneIndex {
    origin_m: [f64; 2],
    columns: usize,
    rows: usize,
    /// For each cell, indices into the zone list, ascending (= lookup order).
    cells: Vec<Vec<u16>>,
}

impl ZoneIndex {
    /// Builds the grid for `zones`.
    pub fn new(zones: &[Zone]) -> ZoneIndex {
        let rects: Vec<_> = zones
            .iter()
            .filter_map(|z| z.polygon.bounding_rect())
            .collect();
        if rects.len() != zones.len() || zones.is_empty() {
            return ZoneIndex::default();
        }
        let min_x = rects
            .iter()
            .map(|r| r.min().x)
            .fold(f64::INFINITY, f64::min);
        let min_y = rects
            .iter()
            .map(|r| r.min().y)
            .fold(f64::INFINITY, f64::min);
        let max_x = rects
            .iter()
            .map(|r| r.max().x)
            .fold(f64::NEG_INFINITY, f64::max);
        let max_y = rects
            .iter()
            .map(|r| r.max().y)
            .fold(f64::NEG_INFINITY, f64::max);
        let columns = ((max_x - min_x) / CELL_M).ceil() as usize + 1;
        let rows = ((max_y - min_y) / CELL_M).ceil() as usize + 1;
        let mut cells = vec![Vec::new(); columns * rows];
        for (index, rect) in rects.iter().enumerate() {
            let c0 = ((rect.min().x - min_x) / CELL_M).floor() as usize;
            let c1 = ((rect.max().x - min_x) / CELL_M).floor() as usize;
            let r0 = ((rect.min().y - min_y) / CELL_M).floor() as usize;
            let r1 = ((rect.max().y - min_y) / CELL_M).floor() as usize;
            for row in r0..=r1.min(rows - 1) {
                for column in c0..=c1.min(columns - 1) {
                    cells[row * columns + column].push(index as u16);
                }
            }
        }
        ZoneIndex {
            origin_m: [min_x, min_y],
            columns,
            rows,
            cells,
        }
    }

    /// The first zone (in lookup order) whose polygon holds the point.
    pub fn zone_at(&self, zones: &[Zone], x_m: f64, y_m: f64) -> Option<ZoneId> {
        let column = ((x_m - self.origin_m[0]) / CELL_M).floor();
        let row = ((y_m - self.origin_m[1]) / CELL_M).floor();
        if !(column >= 0.0 && row >= 0.0) {
            return None;
        }
        let (column, row) = (column as usize, row as usize);
        if column >= self.columns || row >= self.rows {
            return None;
        }
        let point = Coord { x: x_m, y: y_m };
        self.cells[row * self.columns + column]
            .iter()
            .map(|&i| &zones[i as usize])
            .find(|zone| zone.polygon.contains(&point))
            .map(|zone| zone.id)
    }
}
