//! Errors and warnings about a team file, each naming the file, the field path and,
//! where the TOML source gives it, the line.

use std::fmt;
use std::path::{Path, PathBuf};

use toml::de::{DeTable, DeValue};

use crate::limits;

/// One step of a field path: a table key or an array index.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Seg {
    Key(String),
    Index(usize),
}

/// A dotted field path such as `robot[3].quadrant`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct FieldPath(pub Vec<Seg>);

impl FieldPath {
    pub fn root() -> Self {
        Self(Vec::new())
    }
    /// Parses `a.b[2].c` (the notation [`fmt::Display`] prints).
    pub fn parse(text: &str) -> Self {
        let mut segs = Vec::new();
        for part in text.split('.').filter(|p| !p.is_empty()) {
            let mut rest = part;
            if let Some(open) = rest.find('[') {
                segs.push(Seg::Key(rest[..open].to_string()));
                rest = &rest[open..];
                while let Some(close) = rest.find(']') {
                    if let Ok(i) = rest[1..close].parse() {
                        segs.push(Seg::Index(i));
                    }
                    rest = &rest[close + 1..];
                }
            } else {
                segs.push(Seg::Key(rest.to_string()));
            }
        }
        Self(segs)
    }
    pub fn key(&self, k: &str) -> Self {
        let mut p = self.clone();
        p.0.push(Seg::Key(k.to_string()));
        p
    }
    pub fn index(&self, i: usize) -> Self {
        let mut p = self.clone();
        p.0.push(Seg::Index(i));
        p
    }
}

impl fmt::Display for FieldPath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.0.is_empty() {
            return write!(f, "(top level)");
        }
        for (k, seg) in self.0.iter().enumerate() {
            match seg {
                Seg::Key(name) if k == 0 => write!(f, "{name}")?,
                Seg::Key(name) => write!(f, ".{name}")?,
                Seg::Index(i) => write!(f, "[{i}]")?,
            }
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Severity {
    Error,
    Warning,
}

/// One finding about a team file.
#[derive(Debug, Clone, PartialEq)]
pub struct Diagnostic {
    pub severity: Severity,
    pub path: FieldPath,
    pub line: Option<usize>,
    pub message: String,
}

impl Diagnostic {
    pub fn error(path: FieldPath, message: impl Into<String>) -> Self {
        Self {
            severity: Severity::Error,
            path,
            line: None,
            message: message.into(),
        }
    }
    pub fn warning(path: FieldPath, message: impl Into<String>) -> Self {
        Self {
            severity: Severity::Warning,
            path,
            line: None,
            message: message.into(),
        }
    }
    /// Renders as `file:line: error: field: message`.
    pub fn render(&self, file: &Path) -> String {
        let kind = match self.severity {
            Severity::Error => "error",
            Severity::Warning => "warning",
        };
        match self.line {
            Some(line) => format!(
                "{}:{line}: {kind}: {}: {}",
                file.display(),
                self.path,
                self.message
            ),
            None => format!(
                "{}: {kind}: {}: {}",
                file.display(),
                self.path,
                self.message
            ),
        }
    }
}

/// A team file that could not be loaded: every error found, and the warnings.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError {
    pub file: PathBuf,
    /// What the file is, for the message: "team config", "faults file".
    pub kind: &'static str,
    pub diagnostics: Vec<Diagnostic>,
}

impl ConfigError {
    /// The text of the config file at `path`, at most [`limits::MAX_FILE_BYTES`] long; an
    /// unreadable or longer file is an error naming it.
    pub fn read(path: &Path, kind: &'static str) -> Result<String, ConfigError> {
        read_capped(path, limits::MAX_FILE_BYTES).map_err(|e| ConfigError {
            file: path.to_path_buf(),
            kind,
            diagnostics: vec![Diagnostic::error(
                FieldPath::root(),
                format!("cannot read the file: {e}"),
            )],
        })
    }

    pub fn errors(&self) -> impl Iterator<Item = &Diagnostic> {
        self.diagnostics
            .iter()
            .filter(|d| d.severity == Severity::Error)
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let n = self.errors().count();
        writeln!(
            f,
            "{}: {n} error{} in {}",
            self.file.display(),
            if n == 1 { "" } else { "s" },
            self.kind
        )?;
        for d in &self.diagnostics {
            writeln!(f, "  {}", d.render(&self.file))?;
        }
        Ok(())
    }
}

impl std::error::Error for ConfigError {}

/// The UTF-8 text of the file at `path` if it holds at most `cap` bytes. Only a regular
/// file (or a link to one) is opened: a FIFO would block the open until a writer comes,
/// and a device is no config. Reads at most `cap + 1` bytes, so a growing file cannot
/// exhaust memory.
pub fn read_capped(path: &Path, cap: u64) -> std::io::Result<String> {
    use std::io::Read;
    regular_file(path)?;
    let mut text = String::new();
    std::fs::File::open(path)?
        .take(cap + 1)
        .read_to_string(&mut text)?;
    if text.len() as u64 > cap {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("it is longer than {} bytes, the cap for a config file", cap),
        ));
    }
    Ok(text)
}

/// Ok if `path` is a regular file (a link is followed), else an error saying what it is
/// (a FIFO, a device, a directory, a socket).
pub fn regular_file(path: &Path) -> std::io::Result<()> {
    use std::os::unix::fs::FileTypeExt;
    let t = std::fs::metadata(path)?.file_type();
    let what = if t.is_file() {
        return Ok(());
    } else if t.is_fifo() {
        "a FIFO"
    } else if t.is_char_device() || t.is_block_device() {
        "a device"
    } else if t.is_dir() {
        "a directory"
    } else if t.is_socket() {
        "a socket"
    } else {
        "not a file"
    };
    Err(std::io::Error::new(
        std::io::ErrorKind::InvalidInput,
        format!("it is {what}, not a regular file"),
    ))
}

/// The field path of the value or key at byte `offset` of a TOML text (for a serde error's
/// span): the innermost key or value containing it, else the table whose header comes
/// last before it (toml spans a `[table]` by its header only).
pub fn field_at(text: &str, offset: usize) -> FieldPath {
    fn walk(
        table: &DeTable<'_>,
        path: &FieldPath,
        offset: usize,
        hit: &mut Option<FieldPath>,
        header: &mut (usize, FieldPath),
    ) {
        for (key, value) in table.iter() {
            let here = path.key(key.get_ref());
            visit(value, key.span(), here, offset, hit, header);
        }
    }
    fn visit(
        value: &toml::Spanned<DeValue<'_>>,
        key: std::ops::Range<usize>,
        here: FieldPath,
        offset: usize,
        hit: &mut Option<FieldPath>,
        header: &mut (usize, FieldPath),
    ) {
        let span = value.span();
        let inside = key.contains(&offset) || span.contains(&offset);
        let deeper =
            |hit: &Option<FieldPath>| hit.as_ref().is_none_or(|h| h.0.len() < here.0.len());
        match value.get_ref() {
            DeValue::Table(t) => {
                if span.contains(&offset) && deeper(hit) {
                    *hit = Some(here.clone());
                } else if span.start <= offset && span.start >= header.0 {
                    *header = (span.start, here.clone());
                }
                walk(t, &here, offset, hit, header);
            }
            DeValue::Array(a) => {
                for (i, item) in a.iter().enumerate() {
                    visit(item, 0..0, here.index(i), offset, hit, header);
                }
                if inside && hit.is_none() {
                    *hit = Some(here);
                }
            }
            _ => {
                if inside && deeper(hit) {
                    *hit = Some(here);
                }
            }
        }
    }
    let Ok(root) = DeTable::parse(text) else {
        return FieldPath::root();
    };
    let mut hit = None;
    let mut header = (0, FieldPath::root());
    walk(
        root.get_ref(),
        &FieldPath::root(),
        offset,
        &mut hit,
        &mut header,
    );
    hit.unwrap_or(header.1)
}

/// Maps field paths to source lines using toml's spanned parse tree.
pub struct SourceMap<'a> {
    text: &'a str,
    root: Option<DeTable<'a>>,
}

impl<'a> SourceMap<'a> {
    pub fn new(text: &'a str) -> Self {
        let root = DeTable::parse(text).ok().map(|t| t.into_inner());
        Self { text, root }
    }

    /// 1-based line of a byte offset.
    pub fn line_of(&self, offset: usize) -> usize {
        self.text[..offset.min(self.text.len())]
            .bytes()
            .filter(|&b| b == b'\n')
            .count()
            + 1
    }

    /// Line of the deepest existing prefix of `path` (the field itself when it exists,
    /// else the table that should hold it).
    pub fn line(&self, path: &FieldPath) -> Option<usize> {
        let root = self.root.as_ref()?;
        let mut best: Option<usize> = None;
        let mut table: Option<&DeTable<'_>> = Some(root);
        let mut array: Option<&[toml::Spanned<DeValue<'_>>]> = None;
        for seg in &path.0 {
            let next = match (seg, table, array) {
                (Seg::Key(k), Some(t), _) => t
                    .iter()
                    .find(|(key, _)| key.get_ref().as_ref() == k.as_str())
                    .map(|(key, v)| (key.span().start, v)),
                (Seg::Index(i), _, Some(a)) => a.get(*i).map(|v| (v.span().start, v)),
                _ => None,
            };
            let Some((start, value)) = next else { break };
            best = Some(start);
            table = None;
            array = None;
            match value.get_ref() {
                DeValue::Table(t) => table = Some(t),
                DeValue::Array(a) => array = Some(a.as_ref()),
                _ => {}
            }
        }
        best.map(|o| self.line_of(o))
    }

    /// Fills in the line of every diagnostic that has none.
    pub fn locate(&self, diagnostics: &mut [Diagnostic]) {
        for d in diagnostics.iter_mut().filter(|d| d.line.is_none()) {
            d.line = self.line(&d.path);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_print_and_parse() {
        let p = FieldPath::root().key("robot").index(3).key("quadrant");
        assert_eq!(p.to_string(), "robot[3].quadrant");
        assert_eq!(FieldPath::parse("robot[3].quadrant"), p);
    }

    #[test]
    fn lines_are_found_for_nested_fields() {
        let text = "name = \"x\"\n\n[design]\nk_low = 1\ntau = [1, 2]\n\n[[robot]]\nid = 1\n\n[[robot]]\nid = 2\nquadrant = 5\n";
        let map = SourceMap::new(text);
        assert_eq!(map.line(&FieldPath::parse("design.tau")), Some(5));
        assert_eq!(map.line(&FieldPath::parse("robot[1].quadrant")), Some(12));
        // A missing field points at its table's header.
        assert_eq!(map.line(&FieldPath::parse("robot[1].position")), Some(10));
    }
}
