//! Where a location's Lanelet2 map lies in a dataset folder, as lxd-io 0.4.10 looks for it
//! (`Dataset._explore_maps_dir`, `_find_lanelet2_maps`).

use std::path::{Path, PathBuf};

/// The Lanelet2 map of location `location_id` in the dataset folder that holds `data_dir`,
/// where there is one, and any note about the search (several maps for one location).
pub fn find(data_dir: &Path, location_id: u32) -> (Option<PathBuf>, Vec<String>) {
    let mut roots = vec![data_dir.to_path_buf()];
    if let Some(parent) = data_dir
        .parent()
        .filter(|_| data_dir.file_name().is_some_and(|n| n == "data"))
    {
        roots.insert(0, parent.to_path_buf());
    }
    let mut found = Vec::new();
    for root in roots {
        for dir in ["lanelet2", "lanelets", "lanelet"] {
            collect_osm(&root.join("maps").join(dir), &mut found);
        }
        if !found.is_empty() {
            break;
        }
    }
    found.sort();
    let mut matching = found
        .into_iter()
        .filter(|p| osm_location(p) == Some(location_id));
    let first = matching.next();
    let others: Vec<String> = matching.map(|p| p.display().to_string()).collect();
    let notes = match (&first, others.is_empty()) {
        (Some(first), false) => vec![format!(
            "several Lanelet2 maps for location {location_id}: used {}, not {}",
            first.display(),
            others.join(", ")
        )],
        _ => Vec::new(),
    };
    (first, notes)
}

/// A map's path from its dataset folder on (`maps/lanelets/0_neuweiler/location0.osm`): from
/// its last `maps` component, or its file name where it has none.
pub fn dataset_relative(path: &Path) -> String {
    let components: Vec<_> = path.components().collect();
    let from = components
        .iter()
        .rposition(|c| c.as_os_str() == "maps")
        .unwrap_or(components.len().saturating_sub(1));
    components[from..]
        .iter()
        .map(|c| c.as_os_str().to_string_lossy())
        .collect::<Vec<_>>()
        .join("/")
}

fn collect_osm(dir: &Path, found: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            collect_osm(&path, found);
        } else if path.extension().is_some_and(|e| e == "osm") {
            found.push(path);
        }
    }
}

/// The location id a map file's name gives (see the module's documentation).
fn osm_location(path: &Path) -> Option<u32> {
    let stem = path.file_stem()?.to_str()?;
    let digits: String = match stem.strip_prefix("location") {
        Some(rest) => {
            let tail: Vec<char> = rest
                .chars()
                .rev()
                .take_while(char::is_ascii_digit)
                .collect();
            tail.into_iter().rev().collect()
        }
        None => stem.chars().take_while(char::is_ascii_digit).collect(),
    };
    digits.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn maps_are_found_where_lxd_io_looks_for_them() {
        let root = std::env::temp_dir().join(format!("roundview-maps-{}", std::process::id()));
        let data = root.join("data");
        let lanelets = root.join("maps/lanelets");
        std::fs::create_dir_all(&data).unwrap();
        std::fs::create_dir_all(lanelets.join("0_Neuweiler")).unwrap();
        std::fs::create_dir_all(lanelets.join("1_Kackertstrasse")).unwrap();
        std::fs::create_dir_all(root.join("maps/opendrive/0_Neuweiler")).unwrap();
        std::fs::write(lanelets.join("0_Neuweiler/location0.osm"), "<osm/>").unwrap();
        std::fs::write(
            lanelets.join("1_Kackertstrasse/1_kackertstrasse.osm"),
            "<osm/>",
        )
        .unwrap();
        std::fs::write(root.join("maps/opendrive/0_Neuweiler/neuweiler.xodr"), "").unwrap();
        assert_eq!(
            find(&data, 0).0,
            Some(lanelets.join("0_Neuweiler/location0.osm"))
        );
        assert_eq!(
            find(&data, 1).0,
            Some(lanelets.join("1_Kackertstrasse/1_kackertstrasse.osm"))
        );
        assert_eq!(find(&data, 2), (None, vec![]));
        assert_eq!(
            dataset_relative(&lanelets.join("0_Neuweiler/location0.osm")),
            "maps/lanelets/0_Neuweiler/location0.osm"
        );
        assert_eq!(dataset_relative(Path::new("elsewhere/x.osm")), "x.osm");
        assert_eq!(find(&root.join("elsewhere"), 0), (None, vec![]));
        std::fs::write(lanelets.join("0_Neuweiler/location0_old.osm"), "<osm/>").unwrap();
        assert_eq!(osm_location(Path::new("location12.osm")), Some(12));
        assert_eq!(osm_location(Path::new("location0_old.osm")), None);
        std::fs::write(lanelets.join("0_copy.osm"), "<osm/>").unwrap();
        let (found, notes) = find(&data, 0);
        assert_eq!(found, Some(lanelets.join("0_Neuweiler/location0.osm")));
        assert!(
            notes[0].contains("several Lanelet2 maps for location 0"),
            "{notes:?}"
        );
        std::fs::remove_dir_all(&root).unwrap();
    }
}
