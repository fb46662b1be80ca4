//! Lanelet2's OSM XML, read with quick-xml: the nodes' positions, the ways (line strings)
//! with their `type` and `subtype` tags, and the `type=lanelet` relations' left and right
//! ways; errors name the line.

use std::collections::HashMap;

use quick_xml::events::{BytesStart, Event};
use quick_xml::reader::Reader;

use super::MapError;

/// What is read of the file: nodes, ways and lanelets.
pub(super) struct Parsed {
    /// Latitude and longitude of each node, degrees.
    pub nodes: HashMap<i64, (f64, f64)>,
    /// The ways, in file order.
    pub ways: Vec<Way>,
    /// The lanelets.
    pub lanelets: Vec<Lanelet>,
}

/// A way: its id, the line it starts on, its nodes and its `type` and `subtype` tags.
pub(super) struct Way {
    pub id: i64,
    pub line: usize,
    pub nodes: Vec<i64>,
    pub kind: Option<String>,
    pub subtype: Option<String>,
}

/// A lanelet's left and right ways.
pub(super) struct Lanelet {
    pub left: i64,
    pub right: i64,
}

/// The element being read: tags and members go to it.
enum Open {
    None,
    Way(Way),
    Relation {
        line: usize,
        id: i64,
        is_lanelet: bool,
        left: Option<i64>,
        right: Option<i64>,
    },
}

/// Reads the file's nodes, ways and lanelets (`file` names it in errors).
pub(super) fn parse(file: &str, osm: &[u8]) -> Result<Parsed, MapError> {
    let text = std::str::from_utf8(osm).map_err(|e| MapError::Format {
        file: file.to_string(),
        line: line_of(osm, e.valid_up_to()),
        message: "not UTF-8 text (OSM XML is UTF-8)".into(),
    })?;
    let mut reader = Reader::from_str(text);
    let mut parsed = Parsed {
        nodes: HashMap::new(),
        ways: Vec::new(),
        lanelets: Vec::new(),
    };
    let mut open = Open::None;
    let mut saw_root = false;
    let mut lines = LineCounter::default();
    loop {
        let at = reader.buffer_position() as usize;
        let event = reader.read_event().map_err(|e| MapError::Format {
            file: file.to_string(),
            line: line_of(osm, reader.error_position() as usize),
            message: format!("not well-formed XML: {e}"),
        })?;
        let line = lines.line_at(osm, at);
        let fail = |message: String| MapError::Format {
            file: file.to_string(),
            line,
            message,
        };
        let (e, self_closing) = match event {
            Event::Start(e) => (e, false),
            Event::Empty(e) => (e, true),
            Event::End(e) => {
                if holds_children(e.local_name().as_ref()) {
                    close(file, &mut open, &mut parsed)?;
                }
                continue;
            }
            Event::Eof => break,
            _ => continue,
        };
        let attributes = Attributes::of(&e, &reader).map_err(fail)?;
        let name = e.local_name();
        match name.as_ref() {
            b"osm" => saw_root = true,
            b"node" => {
                let id = attributes.integer("id").map_err(fail)?;
                let lat = attributes.float("lat").map_err(fail)?;
                let lon = attributes.float("lon").map_err(fail)?;
                if !(-90.0..=90.0).contains(&lat) || !(-180.0..=180.0).contains(&lon) {
                    return Err(fail(format!(
                        "node {id}: lat {lat}, lon {lon} is not a WGS84 position"
                    )));
                }
                parsed.nodes.insert(id, (lat, lon));
            }
            b"way" => {
                open = Open::Way(Way {
                    id: attributes.integer("id").map_err(fail)?,
                    line,
                    nodes: Vec::new(),
                    kind: None,
                    subtype: None,
                });
            }
            b"relation" => {
                open = Open::Relation {
                    line,
                    id: attributes.integer("id").map_err(fail)?,
                    is_lanelet: false,
                    left: None,
                    right: None,
                };
            }
            b"nd" => {
                if let Open::Way(way) = &mut open {
                    way.nodes.push(attributes.integer("ref").map_err(fail)?);
                }
            }
            b"tag" => {
                let key = attributes.text("k").map_err(fail)?;
                let value = attributes.text("v").map_err(fail)?;
                match (&mut open, key) {
                    (Open::Way(way), "type") => way.kind = Some(value.to_string()),
                    (Open::Way(way), "subtype") => way.subtype = Some(value.to_string()),
                    (Open::Relation { is_lanelet, .. }, "type") => {
                        *is_lanelet = value == "lanelet";
                    }
                    _ => {}
                }
            }
            b"member" => {
                if let Open::Relation { left, right, .. } = &mut open {
                    let is_way = attributes.text("type").map_err(fail)? == "way";
                    match attributes.text("role").map_err(fail)? {
                        "left" if is_way => {
                            *left = Some(attributes.integer("ref").map_err(fail)?);
                        }
                        "right" if is_way => {
                            *right = Some(attributes.integer("ref").map_err(fail)?);
                        }
                        _ => {}
                    }
                }
            }
            _ => {}
        }
        // A self-closing way or relation (`<way id="1"/>`) has nothing inside.
        if self_closing && holds_children(name.as_ref()) {
            close(file, &mut open, &mut parsed)?;
        }
    }
    if !saw_root {
        return Err(MapError::Format {
            file: file.to_string(),
            line: 1,
            message: "no <osm> element: not an OSM XML file".into(),
        });
    }
    Ok(parsed)
}

/// Whether an element holds tags or members (ways and relations).
fn holds_children(name: &[u8]) -> bool {
    matches!(name, b"way" | b"relation")
}

fn close(file: &str, open: &mut Open, parsed: &mut Parsed) -> Result<(), MapError> {
    match std::mem::replace(open, Open::None) {
        Open::None => {}
        Open::Way(way) => parsed.ways.push(way),
        Open::Relation {
            line,
            id,
            is_lanelet: true,
            left,
            right,
        } => match (left, right) {
            (Some(left), Some(right)) => parsed.lanelets.push(Lanelet { left, right }),
            _ => {
                return Err(MapError::Format {
                    file: file.to_string(),
                    line,
                    message: format!(
                        "lanelet {id} lacks its left or right way member \
                         (<member type=\"way\" role=\"left\"/\"right\">)"
                    ),
                });
            }
        },
        Open::Relation { .. } => {}
    }
    Ok(())
}

/// An element's attributes, unescaped.
struct Attributes {
    values: Vec<(String, String)>,
    name: String,
}

impl Attributes {
    fn of(e: &BytesStart<'_>, reader: &Reader<&[u8]>) -> Result<Attributes, String> {
        let name = String::from_utf8_lossy(e.local_name().as_ref()).into_owned();
        let mut values = Vec::new();
        for attribute in e.attributes() {
            let attribute = attribute.map_err(|err| format!("<{name}>: {err}"))?;
            let key = String::from_utf8_lossy(attribute.key.local_name().as_ref()).into_owned();
            let value = attribute
                .decode_and_unescape_value(reader.decoder())
                .map_err(|err| format!("<{name}> attribute {key}: {err}"))?;
            values.push((key, value.into_owned()));
        }
        Ok(Attributes { values, name })
    }

    fn text(&self, key: &str) -> Result<&str, String> {
        self.values
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
            .ok_or_else(|| format!("<{}> lacks its {key} attribute", self.name))
    }

    fn integer(&self, key: &str) -> Result<i64, String> {
        let text = self.text(key)?;
        text.trim()
            .parse()
            .map_err(|_| format!("<{}> {key}=\"{text}\" is not an integer id", self.name))
    }

    fn float(&self, key: &str) -> Result<f64, String> {
        let text = self.text(key)?;
        text.trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("<{}> {key}=\"{text}\" is not a number", self.name))
    }
}

/// The line of each element as the reader moves on, counting only the bytes since the last
/// one (counting from the start at every element made a map of 80,000 nodes take minutes).
#[derive(Default)]
struct LineCounter {
    offset: usize,
    line: usize,
}

impl LineCounter {
    fn line_at(&mut self, bytes: &[u8], offset: usize) -> usize {
        let offset = offset.min(bytes.len());
        if offset >= self.offset {
            self.line += memchr_count(&bytes[self.offset..offset]);
            self.offset = offset;
        } else {
            (self.offset, self.line) = (offset, memchr_count(&bytes[..offset]));
        }
        1 + self.line
    }
}

fn memchr_count(bytes: &[u8]) -> usize {
    memchr::memchr_iter(b'\n', bytes).count()
}

fn line_of(bytes: &[u8], offset: usize) -> usize {
    1 + memchr_count(&bytes[..offset.min(bytes.len())])
}
