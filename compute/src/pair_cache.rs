//! The exact two-body tables ([`ExactPairTable`]) of each particle model: built once per
//! process and kept in memory, and kept on disk across processes, so that workers of a
//! cluster and later runs read a table instead of rebuilding it.
//!
//! **Where.** The directory given by [`set_cache_dir`] (the CLI's `--cache-dir`), else
//! `$CSM_CACHE_DIR`, else the platform cache directory (`$XDG_CACHE_HOME/csm` or
//! `~/.cache/csm` on Linux). One file per particle model, named by its parameters and the
//! table format (`pair-v1-gamma0.9-y20.bin`; all hard spheres share `pair-v1-hard-spheres.bin`).
//!
//! **Safe to share.** A table is written to a temporary file in the same directory and renamed
//! into place, so a reader on the same filesystem (workers of a Slurm job on a shared disk)
//! sees a whole file or none; two processes building the same table at once both rename a
//! complete file, and the last one stays. A file is trusted only after its magic, format
//! version, parameters, length and CRC-32 check out; anything else is rebuilt with a warning.
//! A cache that cannot be written costs a rebuild next time, never the job.
//!
//! File layout (little-endian): `CSM-PAIR`, format `u32` ([`TABLE_FORMAT`]), hard-sphere flag
//! `u8`, gamma and y `f64` (hard spheres: 1 and inf), exact order and grid points `u32`, min gap
//! and gap scale `f64`, the Aitken step `f64`, the exact functions (points x 10 `f64`), the
//! grand resistances (points x 484 `f64`), then the CRC-32 of everything before it.

use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Instant;

use csm_physics::single_particle::{Coefficients, Method};
use csm_physics::two_body::{
    EXACT_ORDER, ExactPairTable, GAP_SCALE, GRID_POINTS, MIN_GAP, TABLE_FORMAT,
};

const MAGIC: &[u8; 8] = b"CSM-PAIR";
const GRAND_LEN: usize = 22 * 22;
const FILE_PREFIX: &str = "pair-v";

/// Why a stored table was not used.
#[derive(Debug, thiserror::Error)]
pub enum CacheError {
    #[error("{0}")]
    Io(#[from] std::io::Error),
    #[error("not a table of this format: {0}")]
    Foreign(String),
    #[error("corrupt: {0}")]
    Corrupt(String),
    #[error("the table could not be built: {0}")]
    Build(String),
}

/// The particle model a table belongs to: hard spheres are one model whatever (gamma, y)
/// named them (gamma = 1, or y = inf).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModelKey {
    pub hard_sphere: bool,
    pub gamma: f64,
    pub y: f64,
}

impl ModelKey {
    pub fn of(coefficients: &Coefficients) -> ModelKey {
        if coefficients.method == Method::HardSphereLimit {
            ModelKey {
                hard_sphere: true,
                gamma: 1.0,
                y: f64::INFINITY,
            }
        } else {
            ModelKey {
                hard_sphere: false,
                gamma: coefficients.particle.gamma(),
                y: coefficients.particle.y(),
            }
        }
    }

    /// The file name of this model's table (f64 `Display` round-trips, so it is exact).
    pub fn file_name(&self) -> String {
        if self.hard_sphere {
            format!("{FILE_PREFIX}{TABLE_FORMAT}-hard-spheres.bin")
        } else {
            format!(
                "{FILE_PREFIX}{TABLE_FORMAT}-gamma{}-y{}.bin",
                self.gamma, self.y
            )
        }
    }

    fn bits(&self) -> (bool, u64, u64) {
        (self.hard_sphere, self.gamma.to_bits(), self.y.to_bits())
    }
}

impl std::fmt::Display for ModelKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.hard_sphere {
            write!(f, "hard spheres")
        } else {
            write!(f, "gamma {}, y {}", self.gamma, self.y)
        }
    }
}

static DIR: OnceLock<Option<PathBuf>> = OnceLock::new();

/// Sets the cache directory for this process (`None`: no disk cache). Only the first call
/// counts, and only before the first table is asked for.
pub fn set_cache_dir(dir: Option<PathBuf>) {
    let _ = DIR.set(dir);
}

/// The cache directory in force (see the module docs), `None` when there is none.
pub fn cache_dir() -> Option<PathBuf> {
    DIR.get_or_init(|| match std::env::var_os("CSM_CACHE_DIR") {
        Some(v) if !v.is_empty() => Some(PathBuf::from(v)),
        _ => dirs::cache_dir().map(|d| d.join("csm")),
    })
    .clone()
}

/// Serializes a table (see the module docs for the layout).
pub fn encode(key: &ModelKey, table: &ExactPairTable) -> Vec<u8> {
    let (exact, grand, step) = table.values();
    let mut out = Vec::with_capacity(64 + 8 * exact.len() * (10 + GRAND_LEN));
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&TABLE_FORMAT.to_le_bytes());
    out.push(u8::from(key.hard_sphere));
    for v in [key.gamma, key.y] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out.extend_from_slice(&(EXACT_ORDER as u32).to_le_bytes());
    out.extend_from_slice(&(GRID_POINTS as u32).to_le_bytes());
    for v in [MIN_GAP, GAP_SCALE, step] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    for v in exact.iter().flatten().chain(grand.iter().flatten()) {
        out.extend_from_slice(&v.to_le_bytes());
    }
    let crc = crc32fast::hash(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

/// A little-endian reader over a byte slice.
struct Reader<'a>(&'a [u8]);

impl Reader<'_> {
    fn take(&mut self, n: usize) -> Result<&[u8], CacheError> {
        if self.0.len() < n {
            return Err(CacheError::Corrupt("cut short".into()));
        }
        let (head, rest) = self.0.split_at(n);
        self.0 = rest;
        Ok(head)
    }
    fn u32(&mut self) -> Result<u32, CacheError> {
        Ok(u32::from_le_bytes(
            self.take(4)?.try_into().expect("4 bytes"),
        ))
    }
    fn f64(&mut self) -> Result<f64, CacheError> {
        Ok(f64::from_le_bytes(
            self.take(8)?.try_into().expect("8 bytes"),
        ))
    }
}

/// The model a stored file says it holds, after checking magic, format and CRC.
pub fn decode_key(bytes: &[u8]) -> Result<ModelKey, CacheError> {
    decode(bytes).map(|(key, _)| key)
}

/// Parses and checks a stored table: magic, format version, the build's grid and orders,
/// exact length, CRC-32, finite values.
pub fn decode(bytes: &[u8]) -> Result<(ModelKey, ExactPairTable), CacheError> {
    let mut r = Reader(bytes);
    if r.take(MAGIC.len()).ok() != Some(&MAGIC[..]) {
        return Err(CacheError::Foreign("no csm table header".into()));
    }
    let format = r.u32()?;
    if format != TABLE_FORMAT {
        return Err(CacheError::Foreign(format!(
            "table format {format}, this build reads {TABLE_FORMAT}"
        )));
    }
    if bytes.len() < 4 {
        return Err(CacheError::Corrupt("cut short".into()));
    }
    let (body, tail) = bytes.split_at(bytes.len() - 4);
    let stored = u32::from_le_bytes(tail.try_into().expect("4 bytes"));
    if crc32fast::hash(body) != stored {
        return Err(CacheError::Corrupt(
            "checksum mismatch (cut short or altered)".into(),
        ));
    }
    let hard_sphere = match r.take(1)?[0] {
        0 => false,
        1 => true,
        other => return Err(CacheError::Corrupt(format!("hard-sphere flag {other}"))),
    };
    let key = ModelKey {
        hard_sphere,
        gamma: r.f64()?,
        y: r.f64()?,
    };
    let (order, points) = (r.u32()? as usize, r.u32()? as usize);
    let (min_gap, gap_scale, step) = (r.f64()?, r.f64()?, r.f64()?);
    if order != EXACT_ORDER
        || points != GRID_POINTS
        || min_gap.to_bits() != MIN_GAP.to_bits()
        || gap_scale.to_bits() != GAP_SCALE.to_bits()
    {
        return Err(CacheError::Foreign(format!(
            "grid of {points} points from gap {min_gap}, order {order}"
        )));
    }
    let expected = 8 * points * (10 + GRAND_LEN) + 4;
    if r.0.len() != expected {
        return Err(CacheError::Corrupt(format!(
            "{} bytes of values, expected {expected}",
            r.0.len()
        )));
    }
    let mut exact = Vec::with_capacity(points);
    for _ in 0..points {
        let mut row = [0.0; 10];
        for v in &mut row {
            *v = r.f64()?;
        }
        exact.push(row);
    }
    let mut grand = Vec::with_capacity(points);
    for _ in 0..points {
        grand.push(
            (0..GRAND_LEN)
                .map(|_| r.f64())
                .collect::<Result<Vec<f64>, _>>()?,
        );
    }
    let table = ExactPairTable::from_values(hard_sphere, exact, grand, step)
        .map_err(|e| CacheError::Corrupt(e.to_string()))?;
    Ok((key, table))
}

/// Reads the table of `key` from `dir`: `Ok(None)` when there is no file, an error when there
/// is one that cannot be trusted (another model's included).
pub fn load(dir: &Path, key: &ModelKey) -> Result<Option<ExactPairTable>, CacheError> {
    let path = dir.join(key.file_name());
    let bytes = match std::fs::read(&path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e.into()),
    };
    let (stored, table) = decode(&bytes)?;
    if stored.bits() != key.bits() {
        return Err(CacheError::Foreign(format!(
            "written for {stored}, wanted for {key}"
        )));
    }
    Ok(Some(table))
}

/// Writes the table of `key` into `dir` atomically (temporary file, fsync, rename).
pub fn store(dir: &Path, key: &ModelKey, table: &ExactPairTable) -> Result<PathBuf, CacheError> {
    std::fs::create_dir_all(dir)?;
    let path = dir.join(key.file_name());
    let mut tmp = tempfile::Builder::new()
        .prefix(".pair-")
        .suffix(".tmp")
        .tempfile_in(dir)?;
    tmp.write_all(&encode(key, table))?;
    tmp.as_file().sync_all()?;
    tmp.persist(&path).map_err(|e| CacheError::Io(e.error))?;
    Ok(path)
}

/// Where a table came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Origin {
    /// Already in this process.
    Memory,
    /// Read from the disk cache.
    Disk,
    /// Computed now.
    Built,
}

/// One model's table in this process, built at most once (a failure is kept, as text).
type Slot = Arc<OnceLock<Result<Arc<ExactPairTable>, String>>>;
/// The tables of this process, by [`ModelKey::bits`].
type Slots = Mutex<HashMap<(bool, u64, u64), Slot>>;

fn slots() -> &'static Slots {
    static SLOTS: OnceLock<Slots> = OnceLock::new();
    SLOTS.get_or_init(|| Mutex::new(HashMap::new()))
}

/// Whether the table of this particle model is already in memory (a worker says it is
/// preparing when it is not).
pub fn in_memory(coefficients: &Coefficients) -> bool {
    let key = ModelKey::of(coefficients);
    slots()
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .get(&key.bits())
        .is_some_and(|s| s.get().is_some())
}

/// The exact table of `coefficients`' particle model: from memory, else from the disk cache,
/// else built (and stored). Threads asking for the same model at once wait for one build.
pub fn exact_table(
    coefficients: &Coefficients,
) -> Result<(Arc<ExactPairTable>, Origin), CacheError> {
    let key = ModelKey::of(coefficients);
    let slot = slots()
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .entry(key.bits())
        .or_default()
        .clone();
    let mut origin = Origin::Memory;
    let table = slot.get_or_init(|| {
        let (table, o) = fetch(coefficients, &key, cache_dir().as_deref())?;
        origin = o;
        Ok(Arc::new(table))
    });
    match table {
        Ok(t) => Ok((t.clone(), origin)),
        Err(e) => Err(CacheError::Build(e.clone())),
    }
}

/// Reads or builds (and stores) one table, logging what it does and what it cost.
pub fn fetch(
    coefficients: &Coefficients,
    key: &ModelKey,
    dir: Option<&Path>,
) -> Result<(ExactPairTable, Origin), String> {
    let _span = tracing::info_span!("two_body_table", model = %key).entered();
    let start = Instant::now();
    if let Some(dir) = dir {
        match load(dir, key) {
            Ok(Some(table)) => {
                tracing::info!(seconds = start.elapsed().as_secs_f64(), path = %dir.join(key.file_name()).display(), "two-body table read from the cache");
                return Ok((table, Origin::Disk));
            }
            Ok(None) => {}
            Err(e) => {
                tracing::warn!(error = %e, path = %dir.join(key.file_name()).display(), "cached two-body table not usable; rebuilding it")
            }
        }
    }
    tracing::info!("building the two-body table");
    let table = ExactPairTable::new(coefficients).map_err(|e| e.to_string())?;
    let seconds = start.elapsed().as_secs_f64();
    match dir.map(|d| store(d, key, &table)) {
        Some(Ok(path)) => {
            tracing::info!(seconds, path = %path.display(), "two-body table built and cached")
        }
        Some(Err(e)) => {
            tracing::warn!(seconds, error = %e, "two-body table built; writing it to the cache failed")
        }
        None => tracing::info!(seconds, "two-body table built (no cache directory)"),
    }
    Ok((table, Origin::Built))
}

/// One file of a cache directory.
#[derive(Debug)]
pub struct Entry {
    pub path: PathBuf,
    pub bytes: u64,
    /// The model it holds, or why it cannot be used.
    pub model: Result<ModelKey, CacheError>,
}

/// The table files of `dir` (and leftover temporary files), sorted by name.
pub fn list(dir: &Path) -> std::io::Result<Vec<Entry>> {
    let mut out = Vec::new();
    let read = match std::fs::read_dir(dir) {
        Ok(r) => r,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(out),
        Err(e) => return Err(e),
    };
    for entry in read {
        let entry = entry?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if !is_ours(&name) {
            continue;
        }
        let path = entry.path();
        let bytes = entry.metadata()?.len();
        let model = if name.ends_with(".tmp") {
            Err(CacheError::Corrupt(
                "temporary file of an interrupted write".into(),
            ))
        } else {
            std::fs::read(&path)
                .map_err(CacheError::from)
                .and_then(|b| decode_key(&b))
                .and_then(|k| {
                    if k.file_name() == name {
                        Ok(k)
                    } else {
                        Err(CacheError::Foreign(format!("holds the table of {k}")))
                    }
                })
        };
        out.push(Entry { path, bytes, model });
    }
    out.sort_by(|a, b| a.path.cmp(&b.path));
    Ok(out)
}

fn is_ours(name: &str) -> bool {
    (name.starts_with(FILE_PREFIX) && name.ends_with(".bin"))
        || (name.starts_with(".pair-") && name.ends_with(".tmp"))
}

/// Removes the table files of `dir` (nothing else); returns how many.
pub fn clear(dir: &Path) -> std::io::Result<usize> {
    let mut n = 0;
    for e in list(dir)? {
        std::fs::remove_file(&e.path)?;
        n += 1;
    }
    Ok(n)
}
