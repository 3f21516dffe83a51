//! OctoMap's binary stream (`writeBinaryData`, the `data` of an `octomap_msgs/Octomap` with
//! `binary` set) and its `.bt` file, which is the stream after a short text header.
//!
//! The stream is the tree depth first from the root. Each node that has children is two
//! bytes, children 0–3 then 4–7, two bits a child from the lowest: `00` none, `01` a free leaf,
//! `10` an occupied leaf, `11` a node with children, whose own two bytes follow its parent's in
//! child order.

use std::io::Write;
use std::path::Path;

use super::tree::{Node, OcTree};
use crate::error::{Error, Result};
use crate::output::AtomicFile;

/// The first line of a `.bt` file, as OctoMap checks it.
const FILE_HEADER: &str = "# Octomap OcTree binary file";
/// The tree type OctoMap's readers expect for an occupancy tree.
pub const TREE_ID: &str = "OcTree";

/// A child's two bits: none (unknown).
pub(crate) const NONE: u8 = 0b00;
/// A free leaf.
pub(crate) const FREE: u8 = 0b01;
/// An occupied leaf.
pub(crate) const OCCUPIED: u8 = 0b10;
/// A node with children, whose own bytes follow.
pub(crate) const INNER: u8 = 0b11;

/// The tree's binary stream, appended to `out`. An empty tree is no bytes.
pub fn write_data(tree: &OcTree, out: &mut Vec<u8>) {
    if let Some(root) = &tree.root {
        write_node(root, out);
    }
}

fn write_node(node: &Node, out: &mut Vec<u8>) {
    let Node::Inner(children) = node else { return };
    let mut bytes = [0u8; 2];
    for (i, child) in children.iter().enumerate() {
        let code = match child {
            None => NONE,
            Some(Node::Leaf(false)) => FREE,
            Some(Node::Leaf(true)) => OCCUPIED,
            Some(Node::Inner(_)) => INNER,
        };
        bytes[i / 4] |= code << (2 * (i % 4));
    }
    out.extend_from_slice(&bytes);
    for child in children.iter().flatten() {
        write_node(child, out);
    }
}

/// A tree's binary stream, with what a `.bt` file's header says of it.
#[derive(Debug, Clone, PartialEq)]
pub struct Stream {
    /// The voxel edge, metres.
    pub resolution: f64,
    /// Nodes in the tree, the root among them.
    pub nodes: usize,
    /// The stream (`writeBinaryData`).
    pub data: Vec<u8>,
}

impl Stream {
    /// The stream of `tree`.
    pub fn of(tree: &OcTree) -> Stream {
        let mut data = Vec::new();
        write_data(tree, &mut data);
        Stream {
            resolution: tree.resolution(),
            nodes: tree.node_count(),
            data,
        }
    }

    /// The whole `.bt` file: header then stream.
    pub fn to_bt(&self) -> Vec<u8> {
        let mut out = format!(
            "{FILE_HEADER}\n# (feel free to add / change comments, but leave the first line as it is!)\n#\n\
             id {TREE_ID}\nsize {}\nres {}\ndata\n",
            self.nodes, self.resolution
        )
        .into_bytes();
        out.extend_from_slice(&self.data);
        out
    }

    /// Writes the `.bt` file into `file`, and puts it in place.
    pub fn commit_bt(&self, file: AtomicFile) -> Result<()> {
        let mut w = file.writer()?;
        w.write_all(&self.to_bt())
            .and_then(|_| w.flush())
            .map_err(|e| Error::io(file.path(), e))?;
        drop(w);
        file.commit()
    }
}

/// The whole `.bt` file of `tree`: header then stream.
pub fn to_bt(tree: &OcTree) -> Vec<u8> {
    Stream::of(tree).to_bt()
}

/// Writes `tree` to `path` as a `.bt` file, in place only once complete.
pub fn write_bt(tree: &OcTree, path: &Path) -> Result<()> {
    Stream::of(tree).commit_bt(AtomicFile::create(path)?)
}

/// Reads a binary stream of `size` nodes (`size` 0: an empty tree). `what` names the stream
/// in errors, with the byte offset `base` of its first byte.
pub fn read_data(data: &[u8], resolution: f64, what: &Path, base: usize) -> Result<OcTree> {
    let bad = |at: usize, message: String| Error::Corrupt {
        path: what.to_path_buf(),
        offset: base + at,
        message,
    };
    if data.is_empty() {
        return Ok(OcTree::new(resolution));
    }
    let mut at = 0;
    let root = read_node(data, &mut at, 0, &bad)?;
    if at != data.len() {
        return Err(bad(
            at,
            format!("{} bytes after the tree's end", data.len() - at),
        ));
    }
    Ok(OcTree::with_root(resolution, Some(root)))
}

fn read_node(
    data: &[u8],
    at: &mut usize,
    depth: u32,
    bad: &dyn Fn(usize, String) -> Error,
) -> Result<Node> {
    if depth >= super::tree::DEPTH {
        return Err(bad(*at, "the tree is deeper than 16 levels".into()));
    }
    let Some(bytes) = data.get(*at..*at + 2) else {
        return Err(bad(*at, "the stream ends inside a node".into()));
    };
    *at += 2;
    let codes: [u8; 8] = std::array::from_fn(|i| (bytes[i / 4] >> (2 * (i % 4))) & 0b11);
    let mut children: [Option<Node>; 8] = Default::default();
    for (child, code) in children.iter_mut().zip(codes) {
        *child = match code {
            FREE => Some(Node::Leaf(false)),
            OCCUPIED => Some(Node::Leaf(true)),
            INNER => Some(read_node(data, at, depth + 1, bad)?),
            _ => None,
        };
    }
    Ok(Node::Inner(Box::new(children)))
}

/// Reads a `.bt` file.
pub fn read_bt(path: &Path) -> Result<OcTree> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse_bt(&bytes, path)
}

/// Parses the bytes of a `.bt` file; `path` names it in errors.
pub fn parse_bt(bytes: &[u8], path: &Path) -> Result<OcTree> {
    let bad = |line: usize, message: String| Error::Parse {
        path: path.to_path_buf(),
        line,
        message,
    };
    let mut at = 0;
    let mut line_no = 0;
    let next_line = |at: &mut usize, line_no: &mut usize| -> Option<String> {
        let rest = bytes.get(*at..)?;
        let end = rest.iter().position(|&b| b == b'\n')?;
        *at += end + 1;
        *line_no += 1;
        Some(
            String::from_utf8_lossy(&rest[..end])
                .trim_end_matches('\r')
                .to_string(),
        )
    };
    let first = next_line(&mut at, &mut line_no).unwrap_or_default();
    if !first.starts_with(FILE_HEADER) {
        return Err(bad(
            1,
            format!("not an OctoMap binary file (no '{FILE_HEADER}' line)"),
        ));
    }
    let (mut id, mut size, mut res) = (None, None, None);
    loop {
        let Some(line) = next_line(&mut at, &mut line_no) else {
            return Err(bad(
                line_no + 1,
                "the header ends without a 'data' line".into(),
            ));
        };
        let line_no = line_no;
        let mut words = line.split_whitespace();
        match (words.next(), words.next()) {
            (None, _) => {}
            (Some(w), _) if w.starts_with('#') => {}
            (Some("data"), _) => break,
            (Some("id"), Some(v)) => id = Some(v.to_string()),
            (Some("size"), Some(v)) => {
                size = Some(
                    v.parse::<usize>()
                        .map_err(|_| bad(line_no, format!("size '{v}' is not a count of nodes")))?,
                )
            }
            (Some("res"), Some(v)) => {
                let r = v.parse::<f64>().ok().filter(|r| r.is_finite() && *r > 0.0);
                res = Some(r.ok_or_else(|| {
                    bad(line_no, format!("res '{v}' is not a positive resolution"))
                })?)
            }
            (Some(w), _) => {
                return Err(bad(line_no, format!("unknown header line '{w}'")));
            }
        }
    }
    let header_lines = line_no;
    let missing = |what: &str| bad(header_lines, format!("the header has no '{what}' line"));
    let id = id.ok_or_else(|| missing("id"))?;
    if id != TREE_ID {
        return Err(bad(
            header_lines,
            format!("tree type '{id}', expected '{TREE_ID}'"),
        ));
    }
    let size = size.ok_or_else(|| missing("size"))?;
    let res = res.ok_or_else(|| missing("res"))?;
    let data = &bytes[at..];
    let tree = read_data(if size == 0 { &[] } else { data }, res, path, at)?;
    if tree.node_count() != size {
        return Err(bad(
            header_lines,
            format!(
                "size says {size} nodes, the data holds {}",
                tree.node_count()
            ),
        ));
    }
    Ok(tree)
}
