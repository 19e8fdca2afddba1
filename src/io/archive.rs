//! The HDF5 archive (docs/architecture.md, "Run archive"): one self-describing, H5Part-compatible file per stage.
//!
//! Layout: root attributes (format, versions, dimension, units), `/Step#N` groups of the moving particles
//! (x, y, z, velocity_0..2, pressure, id, kind; attributes TimeValue, step, dt), `/static` for the walls
//! written once, `/case` (the case text and its hash), `/provenance`, and `/series` of per-step diagnostics.
//! For the XDMF index (src/io/xdmf.rs) each particle group also holds `vectors/` (n x 3 virtual views of
//! its columns, no data) and the file `/vertices` (0..N-1).
//! A step group is written whole and flushed before the next, so an interrupted run keeps every complete
//! step; a run's archive also has a backup while the run goes (src/io/backup.rs), because HDF5 itself
//! can leave a file unreadable when its process is killed inside a flush.

use super::hdf::{check_readable, read_str_attr, str_attr};
pub use super::hdf::{init_hdf5, ArchiveError};
use super::series::{AppendableSeries, SeriesOptions};
use crate::engine::scene::{Kind, Particles};
use crate::probes::Probe;
use hdf5::types::VarLenUnicode;
use sha2::{Digest, Sha256};
use std::path::Path;

pub const FORMAT_VERSION: i64 = 1;

/// Provenance of a file: who made it, from what.
#[derive(Debug, Clone, Default)]
pub struct Provenance {
    pub command_line: String,
    pub threads: usize,
    /// Parent file (e.g. the relax file a run starts from) and its SHA-256.
    pub parent: Option<(String, String)>,
}

impl Provenance {
    /// The provenance of this process.
    pub fn here(parent: Option<(String, String)>) -> Provenance {
        Provenance {
            command_line: std::env::args().collect::<Vec<_>>().join(" "),
            threads: rayon::current_num_threads(),
            parent,
        }
    }
}

/// SHA-256 of bytes, hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    let mut h = Sha256::new();
    h.update(bytes);
    hex(h)
}

fn hex(h: Sha256) -> String {
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

/// SHA-256 of a file, hex, read in a stream (a run archive can be larger than memory should hold).
pub fn file_hash(path: &Path) -> std::io::Result<String> {
    let mut h = Sha256::new();
    std::io::copy(&mut std::fs::File::open(path)?, &mut h)?;
    Ok(hex(h))
}

/// Now as ISO 8601 UTC.
pub fn now_iso8601() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    let (days, rem) = (secs.div_euclid(86400), secs.rem_euclid(86400));
    // Civil date from days since 1970-01-01 (H. Hinnant's algorithm).
    let z = days + 719468;
    let era = z.div_euclid(146097);
    let doe = z - era * 146097;
    let yoe = (doe - doe / 1460 + doe / 36524 - doe / 146096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// Writes an archive.
pub struct ArchiveWriter {
    file: hdf5::File,
    path: String,
    steps: usize,
}

/// Chunk length along the particle axis.
const CHUNK: usize = 16384;

impl ArchiveWriter {
    fn err(&self) -> impl Fn(hdf5::Error) -> ArchiveError + '_ {
        move |e| ArchiveError::hdf5(&self.path, &e)
    }

    /// Creates (truncates) the file and writes the root attributes, the case and the provenance.
    pub fn create(
        path: &Path,
        format: &str,
        dimension: u8,
        case_text: &str,
        prov: &Provenance,
    ) -> Result<ArchiveWriter, ArchiveError> {
        init_hdf5();
        let p = path.display().to_string();
        let file = hdf5::File::create(path).map_err(|e| ArchiveError::hdf5(&p, &e))?;
        let w = ArchiveWriter {
            file,
            path: p,
            steps: 0,
        };
        w.write_header(format, dimension, case_text, prov)
            .map_err(w.err())?;
        Ok(w)
    }

    fn write_header(
        &self,
        format: &str,
        dimension: u8,
        case_text: &str,
        prov: &Provenance,
    ) -> hdf5::Result<()> {
        let f = &self.file;
        str_attr(f, "format", format)?;
        f.new_attr::<i64>()
            .create("format_version")?
            .write_scalar(&FORMAT_VERSION)?;
        str_attr(f, "fvp_version", env!("CARGO_PKG_VERSION"))?;
        str_attr(f, "created", &now_iso8601())?;
        f.new_attr::<i64>()
            .create("dimension")?
            .write_scalar(&i64::from(dimension))?;
        str_attr(f, "unit_system", "SI")?;
        let case = f.create_group("case")?;
        case.new_dataset::<VarLenUnicode>()
            .create("text")?
            .write_scalar(&super::hdf::vstr(case_text))?;
        str_attr(&case, "sha256", &sha256_hex(case_text.as_bytes()))?;
        let pv = f.create_group("provenance")?;
        str_attr(
            &pv,
            "git_commit",
            option_env!("FVP_GIT_COMMIT").unwrap_or("unknown"),
        )?;
        let host = std::fs::read_to_string("/etc/hostname").unwrap_or_default();
        str_attr(&pv, "host", host.trim())?;
        pv.new_attr::<i64>()
            .create("threads")?
            .write_scalar(&(prov.threads as i64))?;
        str_attr(&pv, "command_line", &prov.command_line)?;
        let (pf, ph) = prov.parent.clone().unwrap_or_default();
        str_attr(&pv, "parent_file", &pf)?;
        str_attr(&pv, "parent_sha256", &ph)?;
        f.flush()
    }

    /// Reopens an archive to continue it (`--resume`): half-written `incomplete_*` step groups are
    /// removed and numbering continues after the last complete `/Step#N`. Returns the writer and the
    /// complete steps (TimeValue, step, particles).
    pub fn open_append(path: &Path) -> Result<(ArchiveWriter, Vec<StepInfo>), ArchiveError> {
        init_hdf5();
        let contents = inspect(path)?;
        std::fs::OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(|e| super::hdf::io_error(path, &e, true))?;
        let p = path.display().to_string();
        let file = hdf5::File::open_rw(path).map_err(|e| ArchiveError::hdf5(&p, &e))?;
        let w = ArchiveWriter {
            file,
            path: p,
            steps: contents.steps.len(),
        };
        let names = w.file.member_names().map_err(w.err())?;
        for n in names.iter().filter(|n| n.starts_with("incomplete_")) {
            w.file.unlink(n).map_err(w.err())?;
        }
        // A step numbered past a gap is not complete in order: drop it too.
        let mut k = contents.steps.len();
        while w.file.link_exists(&format!("Step#{k}")) {
            w.file.unlink(&format!("Step#{k}")).map_err(w.err())?;
            k += 1;
        }
        crate::io::views::add_missing_views(&w.file).map_err(w.err())?;
        Ok((w, contents.steps))
    }

    /// Removes the snapshots from `/Step#keep` on, so that a resumed run continues from
    /// `/Step#(keep - 1)`.
    pub fn truncate_steps(&mut self, keep: usize) -> Result<(), ArchiveError> {
        for k in (keep..self.steps).rev() {
            self.file.unlink(&format!("Step#{k}")).map_err(self.err())?;
        }
        self.steps = self.steps.min(keep);
        self.file.flush().map_err(self.err())
    }

    /// Makes the next snapshot replace the last one: the state a run wrote when it was interrupted
    /// lies off the snapshot grid, and the run that resumes from it overwrites it with the next
    /// snapshot on the grid (the archive is then the uninterrupted run's).
    pub fn replace_last_step(&mut self) {
        self.steps = self.steps.saturating_sub(1);
    }

    /// Writes the fixed particles (walls, obstacles; and the gate when `with_gate`) once, in `/static`.
    pub fn write_static(&self, p: &Particles, with_gate: bool) -> Result<(), ArchiveError> {
        let sel: Vec<usize> = (0..p.len())
            .filter(|&i| match p.kind[i] {
                Kind::Wall | Kind::Obstacle => true,
                Kind::Gate => with_gate,
                Kind::Fluid => false,
            })
            .collect();
        let g = self.file.create_group("static").map_err(self.err())?;
        write_particles(&g, p, &sel, false).map_err(self.err())?;
        // The XDMF index's forms of the same data (src/io/xdmf.rs): views, no copies.
        crate::io::views::write_views(&g, "/static", sel.len(), false).map_err(self.err())?;
        crate::io::views::write_vertices(&self.file, p.len()).map_err(self.err())?;
        self.file.flush().map_err(self.err())
    }

    /// Writes `/Step#N` (the next number) with the particles selected by `moving`; flushed at once. A
    /// `/Step#N` already there (see [`ArchiveWriter::replace_last_step`]) is replaced once the new one is
    /// complete.
    pub fn write_step(
        &mut self,
        time: f64,
        step: u64,
        dt: f64,
        p: &Particles,
        moving: impl Fn(Kind) -> bool,
    ) -> Result<usize, ArchiveError> {
        self.write_step_with(time, step, dt, p, moving, None)
    }

    /// [`ArchiveWriter::write_step`] with the state a resumed run needs beyond the moving particles
    /// (`/Step#N/restart`, [`write_restart_state`]): every particle's pressure and its warm-start memory
    /// `previous_pressure` (by particle id), and the run's counts so far.
    #[allow(clippy::too_many_arguments)]
    pub fn write_checkpoint(
        &mut self,
        time: f64,
        step: u64,
        dt: f64,
        p: &Particles,
        moving: impl Fn(Kind) -> bool,
        previous_pressure: &[f64],
        counts: RunCounts,
    ) -> Result<usize, ArchiveError> {
        self.write_step_with(time, step, dt, p, moving, Some((previous_pressure, counts)))
    }

    fn write_step_with(
        &mut self,
        time: f64,
        step: u64,
        dt: f64,
        p: &Particles,
        moving: impl Fn(Kind) -> bool,
        restart: Option<(&[f64], RunCounts)>,
    ) -> Result<usize, ArchiveError> {
        let sel: Vec<usize> = (0..p.len()).filter(|&i| moving(p.kind[i])).collect();
        let name = format!("Step#{}", self.steps);
        // Build under a temporary name and link it in when complete, so that a reader never sees a
        // half-written step.
        let tmp = format!("incomplete_{name}");
        let res = (|| -> hdf5::Result<()> {
            if self.file.link_exists(&tmp) {
                self.file.unlink(&tmp)?; // left by a write that failed
            }
            let g = self.file.create_group(&tmp)?;
            g.new_attr::<f64>()
                .create("TimeValue")?
                .write_scalar(&time)?;
            g.new_attr::<i64>()
                .create("step")?
                .write_scalar(&(step as i64))?;
            g.new_attr::<f64>().create("dt")?.write_scalar(&dt)?;
            write_particles(&g, p, &sel, true)?;
            crate::io::views::write_views(&g, &format!("/{name}"), sel.len(), true)?;
            if let Some((prev, counts)) = restart {
                write_restart_state(&g, p, prev, counts)?;
            }
            if self.file.link_exists(&name) {
                self.file.unlink(&name)?;
            }
            self.file.relink(&tmp, &name)?;
            self.file.flush()
        })();
        res.map_err(self.err())?;
        self.steps += 1;
        Ok(self.steps - 1)
    }

    /// Writes named per-step series (equal lengths) under `/series`, each with its unit.
    pub fn write_series(&self, series: &[(&str, &str, Vec<f64>)]) -> Result<(), ArchiveError> {
        let g = match self.file.group("series") {
            Ok(g) => g,
            Err(_) => self.file.create_group("series").map_err(self.err())?,
        };
        for (name, unit, v) in series {
            let ds = g
                .new_dataset_builder()
                .with_data(v.as_slice())
                .create(*name)
                .map_err(self.err())?;
            str_attr(&ds, "units", unit).map_err(self.err())?;
        }
        self.file.flush().map_err(self.err())
    }

    /// Attaches a string attribute to the root (summary figures, stop reasons).
    pub fn root_attr(&self, name: &str, value: &str) -> Result<(), ArchiveError> {
        str_attr(&self.file, name, value).map_err(self.err())
    }

    pub fn steps_written(&self) -> usize {
        self.steps
    }

    pub fn file(&self) -> &hdf5::File {
        &self.file
    }
}

/// A 1-D dataset chunked along the particle axis, shuffled and deflated, with its `units` attribute.
fn chunked_dataset<T: hdf5::H5Type>(
    g: &hdf5::Group,
    name: &str,
    unit: &str,
    data: &[T],
    chunk: usize,
) -> hdf5::Result<hdf5::Dataset> {
    let ds = g
        .new_dataset_builder()
        .with_data(data)
        .chunk(chunk)
        .shuffle()
        .deflate(1)
        .create(name)?;
    str_attr(&ds, "units", unit)?;
    Ok(ds)
}

fn write_particles(
    g: &hdf5::Group,
    p: &Particles,
    sel: &[usize],
    dynamic: bool,
) -> hdf5::Result<()> {
    let n = sel.len();
    let chunk = n.clamp(1, CHUNK);
    let f64_ds =
        |name: &str, unit: &str, v: Vec<f64>| chunked_dataset(g, name, unit, &v, chunk).map(|_| ());
    for (k, axis) in ["x", "y", "z"].iter().enumerate() {
        f64_ds(axis, "m", sel.iter().map(|&i| p.pos[i][k]).collect())?;
    }
    if dynamic {
        for k in 0..3 {
            f64_ds(
                &format!("velocity_{k}"),
                "m/s",
                sel.iter().map(|&i| p.vel[i][k]).collect(),
            )?;
        }
        f64_ds(
            "pressure",
            "Pa",
            sel.iter().map(|&i| p.pressure[i]).collect(),
        )?;
    }
    let ids: Vec<i64> = sel.iter().map(|&i| i64::from(p.id[i])).collect();
    chunked_dataset(g, "id", "1", &ids, chunk)?;
    let kinds: Vec<i32> = sel.iter().map(|&i| p.kind[i] as i32).collect();
    let ds = chunked_dataset(g, "kind", "1", &kinds, chunk)?;
    str_attr(&ds, "meaning", "0 fluid, 1 wall, 2 gate, 3 obstacle")
}

/// What a run has counted up to a snapshot, kept with it so that a run resumed from there counts on
/// from the same figures (simulate.json's `escaped` and `solver.held_at_ambient`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RunCounts {
    /// Fluid particles removed as escaped.
    pub escaped: u64,
    /// Unknowns held at p = 0, summed over the steps.
    pub held_at_ambient: u64,
}

/// `restart/id`, `restart/pressure`, `restart/previous_pressure` in a step group: for every particle of
/// the scene (walls too, whose pressure `/static` does not hold), in ascending id, its pressure and the
/// pressure of the step before, which the next step's warm start extrapolates from; the run's counts as
/// the group's attributes `escaped` and `held_at_ambient`. In a subgroup, which H5Part readers skip.
fn write_restart_state(
    g: &hdf5::Group,
    p: &Particles,
    previous: &[f64],
    counts: RunCounts,
) -> hdf5::Result<()> {
    let mut order: Vec<usize> = (0..p.len()).collect();
    order.sort_unstable_by_key(|&i| p.id[i]);
    let chunk = order.len().clamp(1, CHUNK);
    let r = g.create_group("restart")?;
    for (name, v) in [
        ("escaped", counts.escaped),
        ("held_at_ambient", counts.held_at_ambient),
    ] {
        r.new_attr::<u64>().create(name)?.write_scalar(&v)?;
    }
    let ids: Vec<i64> = order.iter().map(|&i| i64::from(p.id[i])).collect();
    chunked_dataset(&r, "id", "1", &ids, chunk)?;
    let pr: Vec<f64> = order.iter().map(|&i| p.pressure[i]).collect();
    chunked_dataset(&r, "pressure", "Pa", &pr, chunk)?;
    let prev: Vec<f64> = order
        .iter()
        .map(|&i| previous.get(p.id[i] as usize).copied().unwrap_or(f64::NAN))
        .collect();
    chunked_dataset(&r, "previous_pressure", "Pa", &prev, chunk)?;
    Ok(())
}

/// What a resumed run restores beyond the particles of a snapshot ([`read_restart_state`]).
#[derive(Debug, Clone, PartialEq)]
pub struct RestartState {
    /// Particle ids, ascending.
    pub id: Vec<u32>,
    /// Each one's pressure, Pa.
    pub pressure: Vec<f64>,
    /// Each one's pressure of the step before, Pa (NaN where none).
    pub previous_pressure: Vec<f64>,
    /// The run's counts at the snapshot; None in archives written before they were kept.
    pub counts: Option<RunCounts>,
}

impl RestartState {
    /// Sets the pressure of each of `p`'s particles to the stored one (walls included); an error naming
    /// the first particle the state does not hold.
    pub fn apply_pressure(&self, p: &mut Particles) -> Result<(), String> {
        for (i, id) in p.id.iter().enumerate() {
            let k = self
                .id
                .binary_search(id)
                .map_err(|_| format!("restart/id holds no particle {id}"))?;
            p.pressure[i] = self.pressure[k];
        }
        Ok(())
    }

    /// The warm start's memory by particle id, as [`crate::engine::time_step::Simulation`] keeps it.
    pub fn previous_by_id(&self) -> Vec<f64> {
        let n = self.id.last().map_or(0, |&m| m as usize + 1);
        let mut v = vec![f64::NAN; n];
        for (&id, &pr) in self.id.iter().zip(&self.previous_pressure) {
            v[id as usize] = pr;
        }
        v
    }
}

/// The `/Step#N/restart` state of snapshot `step`, or None for a snapshot written without it (the
/// first one, and archives of earlier versions).
pub fn read_restart_state(path: &Path, step: usize) -> Result<Option<RestartState>, ArchiveError> {
    let (f, ps) = open_for_reading(path)?;
    let gname = format!("Step#{step}/restart");
    let Ok(g) = f.group(&gname) else {
        return Ok(None);
    };
    let col = ParticleGroup {
        g: &g,
        file: &ps,
        name: &gname,
    };
    let id = col.integers("id", None)?;
    let n = Some(id.len());
    let pressure = col.floats("pressure", n)?;
    let previous_pressure = col.floats_or_nan("previous_pressure", n)?;
    let mut ids = Vec::with_capacity(id.len());
    for (i, &v) in id.iter().enumerate() {
        let v = u32::try_from(v)
            .map_err(|_| col.bad(format!("/{gname}/id[{i}] = {v} is no particle id")))?;
        if ids.last().is_some_and(|&l| l >= v) {
            return Err(col.bad(format!("/{gname}/id does not increase at {i}")));
        }
        ids.push(v);
    }
    let count = |name: &str| g.attr(name).ok().map(|a| a.read_scalar::<u64>());
    let counts = match (count("escaped"), count("held_at_ambient")) {
        (Some(e), Some(h)) => Some(RunCounts {
            escaped: e.map_err(|e| col.bad(format!("/{gname}@escaped: {e}")))?,
            held_at_ambient: h.map_err(|e| col.bad(format!("/{gname}@held_at_ambient: {e}")))?,
        }),
        _ => None,
    };
    Ok(Some(RestartState {
        id: ids,
        pressure,
        previous_pressure,
        counts,
    }))
}

/// A complete `/Step#N`: TimeValue (s), step number, number of particles.
pub type StepInfo = (f64, i64, usize);

/// What an archive holds, read back.
#[derive(Debug, Clone)]
pub struct ArchiveContents {
    pub format: String,
    pub dimension: i64,
    pub case_text: String,
    pub case_sha256: String,
    /// (TimeValue, step, number of particles) per `/Step#N`.
    pub steps: Vec<StepInfo>,
    pub static_particles: usize,
    pub series: Vec<String>,
}

/// Opens an archive and lists what it holds.
pub fn inspect(path: &Path) -> Result<ArchiveContents, ArchiveError> {
    let (f, ps) = open_for_reading(path)?;
    let at = |what: &str| format!("{ps}:/{what}");
    let format = read_str_attr(&f, "format").map_err(|_| ArchiveError::Format {
        path: ps.clone(),
        message: "no `format` attribute at the root: not an fvp archive".into(),
    })?;
    let dimension = f
        .attr("dimension")
        .and_then(|a| a.read_scalar::<i64>())
        .map_err(|e| ArchiveError::hdf5(&ps, &e))?;
    let case = f
        .group("case")
        .map_err(|e| ArchiveError::hdf5(&at("case"), &e))?;
    let case_text = case
        .dataset("text")
        .and_then(|d| d.read_scalar::<VarLenUnicode>())
        .map_err(|e| ArchiveError::hdf5(&at("case/text"), &e))?
        .as_str()
        .to_string();
    let case_sha256 =
        read_str_attr(&case, "sha256").map_err(|e| ArchiveError::hdf5(&at("case"), &e))?;
    let steps = complete_steps(&f, &ps)?;
    let static_particles = f
        .group("static")
        .and_then(|g| g.dataset("x"))
        .map(|d| d.size())
        .unwrap_or(0);
    let series = f
        .group("series")
        .and_then(|g| g.member_names())
        .unwrap_or_default();
    Ok(ArchiveContents {
        format,
        dimension,
        case_text,
        case_sha256,
        steps,
        static_particles,
        series,
    })
}

/// The complete snapshots `/Step#0`, `/Step#1`, ... in order, up to the first missing number.
fn complete_steps(f: &hdf5::File, ps: &str) -> Result<Vec<StepInfo>, ArchiveError> {
    let mut steps = Vec::new();
    let mut k = 0;
    while let Ok(g) = f.group(&format!("Step#{k}")) {
        let e = |e| ArchiveError::hdf5(&format!("{ps}:/Step#{k}"), &e);
        let t = g
            .attr("TimeValue")
            .and_then(|a| a.read_scalar::<f64>())
            .map_err(e)?;
        let s = g
            .attr("step")
            .and_then(|a| a.read_scalar::<i64>())
            .map_err(e)?;
        let n = g.dataset("x").map(|d| d.size()).map_err(e)?;
        steps.push((t, s, n));
        k += 1;
    }
    Ok(steps)
}

/// Reads `/Step#k` and `/static` back into particles (static first, then the step's particles). Each
/// dataset is checked first — one dimension, floating point for positions, velocities and pressure and
/// integers for id and kind, one value per particle, finite values, known kinds — and the ids must be
/// unique; errors name the file and the dataset.
pub fn read_particles(path: &Path, step: usize) -> Result<Particles, ArchiveError> {
    let (f, ps) = open_for_reading(path)?;
    let mut p = Particles::default();
    for (gname, dynamic) in [
        ("static".to_string(), false),
        (format!("Step#{step}"), true),
    ] {
        let g = f
            .group(&gname)
            .map_err(|e| ArchiveError::hdf5(&format!("{ps}:/{gname}"), &e))?;
        let col = ParticleGroup {
            g: &g,
            file: &ps,
            name: &gname,
        };
        let x = col.floats("x", None)?;
        let n = Some(x.len());
        let (y, z) = (col.floats("y", n)?, col.floats("z", n)?);
        let id = col.integers("id", n)?;
        let kind = col.integers("kind", n)?;
        let (vel, pr) = if dynamic {
            let v = [
                col.floats("velocity_0", n)?,
                col.floats("velocity_1", n)?,
                col.floats("velocity_2", n)?,
            ];
            (v, col.floats("pressure", n)?)
        } else {
            let zero = vec![0.0; x.len()];
            ([zero.clone(), zero.clone(), zero.clone()], zero)
        };
        for i in 0..x.len() {
            let k = u8::try_from(kind[i])
                .ok()
                .and_then(Kind::from_code)
                .ok_or_else(|| {
                    col.bad(format!("/{gname}/kind[{i}] = {} is no kind (0-3)", kind[i]))
                })?;
            let id = u32::try_from(id[i])
                .map_err(|_| col.bad(format!("/{gname}/id[{i}] = {} is no particle id", id[i])))?;
            p.pos.push([x[i], y[i], z[i]]);
            p.vel.push([vel[0][i], vel[1][i], vel[2][i]]);
            p.pressure.push(pr[i]);
            p.kind.push(k);
            p.id.push(id);
        }
    }
    let mut ids = p.id.clone();
    ids.sort_unstable();
    if let Some(w) = ids.windows(2).find(|w| w[0] == w[1]) {
        return Err(ArchiveError::Format {
            path: ps,
            message: format!(
                "particle id {} appears twice in /static and /Step#{step} (ids are unique)",
                w[0]
            ),
        });
    }
    Ok(p)
}

/// The particle datasets of one group, read with their checks.
struct ParticleGroup<'a> {
    g: &'a hdf5::Group,
    file: &'a str,
    name: &'a str,
}

impl ParticleGroup<'_> {
    fn bad(&self, message: String) -> ArchiveError {
        ArchiveError::Format {
            path: self.file.to_string(),
            message,
        }
    }

    /// The dataset `name`, 1-D, of `n` values when `n` is given, of a type `ok` accepts (`what`).
    fn dataset(
        &self,
        name: &str,
        n: Option<usize>,
        what: &str,
        ok: fn(&hdf5::types::TypeDescriptor) -> bool,
    ) -> Result<hdf5::Dataset, ArchiveError> {
        let at = format!("/{}/{name}", self.name);
        let ds = self
            .g
            .dataset(name)
            .map_err(|_| self.bad(format!("{at} is missing")))?;
        if ds.ndim() != 1 {
            return Err(self.bad(format!(
                "{at} has shape {:?}: particle data are one value per particle (1-D)",
                ds.shape()
            )));
        }
        let desc = ds
            .dtype()
            .and_then(|t| t.to_descriptor())
            .map_err(|e| ArchiveError::hdf5(&format!("{}:{at}", self.file), &e))?;
        if !ok(&desc) {
            return Err(self.bad(format!("{at} holds {desc}, not {what}")));
        }
        match n {
            Some(n) if ds.size() != n => Err(self.bad(format!(
                "{at} has {} values but /{}/x has {n} (one per particle)",
                ds.size(),
                self.name
            ))),
            _ => Ok(ds),
        }
    }

    fn floats(&self, name: &str, n: Option<usize>) -> Result<Vec<f64>, ArchiveError> {
        self.floats_except(name, n, |x| !x.is_finite(), "is not finite")
    }

    /// As [`ParticleGroup::floats`], with NaN allowed (it stands for "none").
    fn floats_or_nan(&self, name: &str, n: Option<usize>) -> Result<Vec<f64>, ArchiveError> {
        self.floats_except(name, n, f64::is_infinite, "is infinite")
    }

    /// The floating-point dataset `name`, refused at its first value for which `bad` holds.
    fn floats_except(
        &self,
        name: &str,
        n: Option<usize>,
        bad: fn(f64) -> bool,
        why: &str,
    ) -> Result<Vec<f64>, ArchiveError> {
        let ds = self.dataset(name, n, "floating-point numbers", |t| {
            matches!(t, hdf5::types::TypeDescriptor::Float(_))
        })?;
        let at = format!("{}:/{}/{name}", self.file, self.name);
        let v = ds
            .read_raw::<f64>()
            .map_err(|e| ArchiveError::hdf5(&at, &e))?;
        match v.iter().position(|&x| bad(x)) {
            Some(i) => Err(self.bad(format!("/{}/{name}[{i}] = {} {why}", self.name, v[i]))),
            None => Ok(v),
        }
    }

    fn integers(&self, name: &str, n: Option<usize>) -> Result<Vec<i64>, ArchiveError> {
        let ds = self.dataset(name, n, "integers", |t| {
            use hdf5::types::TypeDescriptor::{Integer, Unsigned};
            matches!(t, Integer(_) | Unsigned(_))
        })?;
        let at = format!("{}:/{}/{name}", self.file, self.name);
        ds.read_raw::<i64>()
            .map_err(|e| ArchiveError::hdf5(&at, &e))
    }
}

/// Any attribute as text: strings as they are, numbers (scalar or array) formatted, other types by
/// their type's name.
pub fn attr_text(loc: &hdf5::Location, name: &str) -> Option<String> {
    let a = loc.attr(name).ok()?;
    let desc = a.dtype().ok()?.to_descriptor().ok()?;
    let scalar = a.is_scalar();
    let text = match desc {
        hdf5::types::TypeDescriptor::VarLenUnicode => {
            a.read_scalar::<VarLenUnicode>().ok()?.to_string()
        }
        hdf5::types::TypeDescriptor::Integer(_)
        | hdf5::types::TypeDescriptor::Unsigned(_)
        | hdf5::types::TypeDescriptor::Boolean => {
            if scalar {
                a.read_scalar::<i64>().ok()?.to_string()
            } else {
                format!("{:?}", a.read_raw::<i64>().ok()?)
            }
        }
        hdf5::types::TypeDescriptor::Float(_) => {
            if scalar {
                a.read_scalar::<f64>().ok()?.to_string()
            } else {
                format!("{:?}", a.read_raw::<f64>().ok()?)
            }
        }
        other => format!("({other})"),
    };
    Some(text)
}

/// Opens an archive for reading — its backup instead while a write to it was cut short
/// (src/io/backup.rs) — and returns the file and its path as text (for error messages).
fn open_for_reading(path: &Path) -> Result<(hdf5::File, String), ArchiveError> {
    init_hdf5();
    let path = &super::backup::readable(path);
    check_readable(path)?;
    let ps = path.display().to_string();
    let f = hdf5::File::open(path).map_err(|e| ArchiveError::hdf5(&ps, &e))?;
    Ok((f, ps))
}

/// Creates `probes/NAME` under `root` (the file's root group; `probes` is made if missing) for one
/// probe, with the attributes of the contract of docs/architecture.md, "Run archive" — `kind`
/// (pressure | level | front), `position` (m, 3 values), `normal` (3 values), `diameter` (m),
/// `estimator`, `units` (of the value) — and the growable columns `time` (s) and `value` (in `units`).
pub fn create_probe_series(
    root: &hdf5::Group,
    probe: &Probe,
    opts: &SeriesOptions,
) -> Result<AppendableSeries, ArchiveError> {
    let err = |e| ArchiveError::hdf5(&super::hdf::location(root), &e);
    let probes = if root.link_exists("probes") {
        root.group("probes").map_err(err)?
    } else {
        root.create_group("probes").map_err(err)?
    };
    let g = probes.create_group(probe.name()).map_err(err)?;
    (|| -> hdf5::Result<()> {
        str_attr(&g, "kind", probe.kind_name())?;
        g.new_attr_builder()
            .with_data(&probe.position())
            .create("position")?;
        g.new_attr_builder()
            .with_data(&probe.normal())
            .create("normal")?;
        g.new_attr::<f64>()
            .create("diameter")?
            .write_scalar(&probe.diameter_m())?;
        str_attr(&g, "estimator", probe.estimator_name())?;
        str_attr(&g, "units", probe.units())
    })()
    .map_err(err)?;
    AppendableSeries::create(&g, &[("time", "s"), ("value", probe.units())], opts)
}

/// One probe of `/probes`, read back: its samples and the attributes that describe it.
#[derive(Debug, Clone, PartialEq)]
pub struct ProbeRecord {
    pub name: String,
    /// `pressure`, `level` or `front`.
    pub kind: String,
    /// The value's unit (Pa or m).
    pub units: String,
    /// Sample times, s.
    pub time: Vec<f64>,
    pub value: Vec<f64>,
}

/// The extent a run archive's series are read to: one row per step up to the last complete snapshot
/// (a run writes its series before each snapshot, so rows past it are from a write that an
/// interruption cut short). None for other archives (a relax file writes its series whole).
#[derive(Debug, Clone, Copy)]
struct Committed {
    snapshot: usize,
    rows: usize,
    time: f64,
}

fn committed(f: &hdf5::File, ps: &str) -> Result<Option<Committed>, ArchiveError> {
    if read_str_attr(f, "format").ok().as_deref() != Some("fvp-run") {
        return Ok(None);
    }
    let steps = complete_steps(f, ps)?;
    Ok(steps.last().map(|&(time, step, _)| Committed {
        snapshot: steps.len() - 1,
        rows: step.max(0) as usize,
        time,
    }))
}

/// Cuts columns read from `group` (named `at`) to the committed rows, after checking that they reach
/// them and that `time` (the first column) increases to the snapshot's time.
fn cut_to_committed(
    cols: &mut [Vec<f64>],
    c: Option<Committed>,
    ps: &str,
    at: &str,
) -> Result<(), ArchiveError> {
    let Some(c) = c else {
        return Ok(());
    };
    let bad = |message: String| ArchiveError::Inconsistent {
        path: ps.to_string(),
        message,
    };
    let rows = cols.iter().map(Vec::len).min().unwrap_or(0);
    if rows < c.rows {
        return Err(bad(format!(
            "{at} has {rows} rows but the last complete snapshot /Step#{} is at step {}",
            c.snapshot, c.rows
        )));
    }
    for col in cols.iter_mut() {
        col.truncate(c.rows);
    }
    let t = &cols[0];
    if let Some(i) = (0..t.len()).find(|&i| !t[i].is_finite() || i > 0 && t[i] <= t[i - 1]) {
        return Err(bad(format!(
            "{at}/time does not increase at row {i} ({} after {})",
            t[i],
            if i > 0 { t[i - 1] } else { f64::NAN }
        )));
    }
    match t.last() {
        Some(&last) if (last - c.time).abs() > 1e-9 * c.time.abs().max(1.0) => Err(bad(format!(
            "{at}/time ends at {last} s at step {} but /Step#{} is at {} s",
            c.rows, c.snapshot, c.time
        ))),
        _ => Ok(()),
    }
}

/// Reads every probe of an archive's `/probes` in name order, one row per step up to the last
/// complete snapshot of a run archive; none when the archive has no `/probes`. An archive whose
/// series stop short of that snapshot or whose times do not increase is refused as inconsistent.
pub fn read_probes(path: &Path) -> Result<Vec<ProbeRecord>, ArchiveError> {
    let (f, ps) = open_for_reading(path)?;
    let Ok(group) = f.group("probes") else {
        return Ok(Vec::new());
    };
    let c = committed(&f, &ps)?;
    let mut out = Vec::new();
    let names = group
        .member_names()
        .map_err(|e| ArchiveError::hdf5(&format!("{ps}:/probes"), &e))?;
    for name in names {
        let at = format!("/probes/{name}");
        let g = group
            .group(&name)
            .map_err(|e| ArchiveError::hdf5(&format!("{ps}:{at}"), &e))?;
        let mut rows = super::series::read_rows(&g, &["time", "value"])?;
        cut_to_committed(&mut rows, c, &ps, &at)?;
        let value = rows.pop().unwrap_or_default();
        out.push(ProbeRecord {
            kind: read_str_attr(&g, "kind").unwrap_or_default(),
            units: read_str_attr(&g, "units").unwrap_or_default(),
            name,
            time: rows.pop().unwrap_or_default(),
            value,
        });
    }
    Ok(out)
}

/// Reads the per-step diagnostics of `/series`: column name and values, to the last complete snapshot
/// of a run archive (checked as [`read_probes`] checks the probes).
pub fn read_series_columns(path: &Path) -> Result<Vec<(String, Vec<f64>)>, ArchiveError> {
    let (f, ps) = open_for_reading(path)?;
    let Ok(g) = f.group("series") else {
        return Ok(Vec::new());
    };
    let mut names = g
        .member_names()
        .map_err(|e| ArchiveError::hdf5(&format!("{ps}:/series"), &e))?;
    // `time` first: the column whose order is checked.
    if let Some(i) = names.iter().position(|n| n == "time") {
        names.swap(0, i);
    }
    let refs: Vec<&str> = names.iter().map(String::as_str).collect();
    let mut cols = super::series::read_rows(&g, &refs)?;
    if refs.first() == Some(&"time") {
        cut_to_committed(&mut cols, committed(&f, &ps)?, &ps, "/series")?;
    }
    let mut out: Vec<(String, Vec<f64>)> = names.into_iter().zip(cols).collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::series::read_rows;
    use crate::probes::{PressureEstimator, PressureSensor};
    use hdf5::types::VarLenUnicode;

    #[test]
    fn probe_group_carries_the_contract_attributes() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.h5");
        let probe = Probe::Pressure(PressureSensor {
            name: "P1".into(),
            centre_m: [1.0, 0.2, 0.05],
            normal: [-2.0, 0.0, 0.0],
            diameter_m: 0.09,
            estimator: PressureEstimator::FluidKernel,
        });
        {
            let f = hdf5::File::create(&path).unwrap();
            let mut s = create_probe_series(&f, &probe, &SeriesOptions::default()).unwrap();
            s.append(&[0.001, 1234.5]).unwrap();
            s.flush().unwrap();
            // A second probe of the same name is an error (the group exists).
            assert!(create_probe_series(&f, &probe, &SeriesOptions::default()).is_err());
        }
        let f = hdf5::File::open(&path).unwrap();
        let g = f.group("probes/P1").unwrap();
        let s = |n: &str| {
            g.attr(n)
                .unwrap()
                .read_scalar::<VarLenUnicode>()
                .unwrap()
                .to_string()
        };
        assert_eq!(s("kind"), "pressure");
        assert_eq!(s("units"), "Pa");
        assert_eq!(s("estimator"), "fluid_kernel");
        let normal = g.attr("normal").unwrap().read_raw::<f64>().unwrap();
        assert_eq!(normal, vec![-1.0, 0.0, 0.0]);
        let pos = g.attr("position").unwrap().read_raw::<f64>().unwrap();
        assert_eq!(pos, vec![1.0, 0.2, 0.05]);
        let dia = g.attr("diameter").unwrap().read_scalar::<f64>().unwrap();
        assert_eq!(dia, 0.09);
        let cols = read_rows(&g, &["time", "value"]).unwrap();
        assert_eq!(cols, vec![vec![0.001], vec![1234.5]]);
    }

    /// A run archive of `n` fluid particles and two walls with snapshots at steps 0 and `rows`, and
    /// `rows` (or `probe_rows`) rows of one probe.
    fn small_run(path: &Path, rows: usize, probe_rows: usize) {
        let mut p = Particles::default();
        p.push([0.0, 0.0, -0.01], Kind::Wall);
        p.push([0.01, 0.0, -0.01], Kind::Wall);
        for i in 0..3 {
            p.push([0.01 * i as f64, 0.0, 0.01], Kind::Fluid);
        }
        let mut w =
            ArchiveWriter::create(path, "fvp-run", 2, "name = \"t\"", &Provenance::default())
                .unwrap();
        w.write_static(&p, false).unwrap();
        let moving = |k: Kind| k == Kind::Fluid;
        w.write_step(0.0, 0, 0.0, &p, moving).unwrap();
        let probe = Probe::Level(crate::probes::LevelGauge {
            name: "g".into(),
            x_m: 0.1,
            y_m: None,
            estimator: Default::default(),
        });
        let mut s = create_probe_series(w.file(), &probe, &SeriesOptions::default()).unwrap();
        for k in 1..=probe_rows {
            s.append(&[k as f64 * 1e-3, 0.2]).unwrap();
        }
        s.flush().unwrap();
        w.write_step(rows as f64 * 1e-3, rows as u64, 1e-3, &p, moving)
            .unwrap();
    }

    #[test]
    fn a_checkpoint_keeps_the_run_s_counts_for_a_resumed_run() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.h5");
        let mut p = Particles::default();
        p.push([0.0, 0.0, -0.01], Kind::Wall);
        p.push([0.0, 0.0, 0.01], Kind::Fluid);
        p.pressure = vec![12.5, 3.0];
        let mut w =
            ArchiveWriter::create(&path, "fvp-run", 2, "name = \"t\"", &Provenance::default())
                .unwrap();
        w.write_static(&p, false).unwrap();
        let moving = |k: Kind| k == Kind::Fluid;
        w.write_step(0.0, 0, 0.0, &p, moving).unwrap();
        let counts = RunCounts {
            escaped: 3,
            held_at_ambient: 21_840,
        };
        w.write_checkpoint(0.01, 10, 1e-3, &p, moving, &[11.0, 2.5], counts)
            .unwrap();
        drop(w);
        // The first snapshot has no restart state; the checkpoint has it, counts and all.
        assert_eq!(read_restart_state(&path, 0).unwrap(), None);
        let s = read_restart_state(&path, 1).unwrap().unwrap();
        assert_eq!(s.counts, Some(counts));
        assert_eq!(
            (s.pressure, s.previous_pressure),
            (vec![12.5, 3.0], vec![11.0, 2.5])
        );
    }

    #[test]
    fn run_series_are_read_to_the_last_complete_snapshot_and_refused_short_of_it() {
        let dir = tempfile::tempdir().unwrap();
        // Rows past the snapshot (a write the interruption cut short) are not read.
        let a = dir.path().join("a.h5");
        small_run(&a, 10, 14);
        let p = read_probes(&a).unwrap();
        assert_eq!(p[0].time.len(), 10);
        assert_eq!(p[0].time[9], 0.01);
        // Rows short of it: refused, naming the file and the dataset.
        let b = dir.path().join("b.h5");
        small_run(&b, 10, 7);
        let e = read_probes(&b).unwrap_err().to_string();
        assert!(
            e.contains("b.h5 is inconsistent")
                && e.contains("/probes/g has 7 rows")
                && e.contains("--resume"),
            "{e}"
        );
    }

    #[test]
    fn particle_data_are_checked_dataset_by_dataset() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.h5");
        small_run(&path, 1, 1);
        assert_eq!(read_particles(&path, 1).unwrap().len(), 5);
        let edit = |f: &dyn Fn(&hdf5::Group)| {
            let copy = dir.path().join("c.h5");
            std::fs::copy(&path, &copy).unwrap();
            {
                let file = hdf5::File::open_rw(&copy).unwrap();
                f(&file.group("Step#1").unwrap());
            }
            read_particles(&copy, 1).unwrap_err().to_string()
        };
        let replace = |g: &hdf5::Group, name: &str| {
            g.unlink(name).unwrap();
        };
        let e = edit(&|g| {
            replace(g, "x");
            g.new_dataset_builder()
                .with_data(&[0.0, 1.0])
                .create("x")
                .unwrap();
        });
        assert!(
            e.contains("/Step#1/y has 3 values but /Step#1/x has 2"),
            "{e}"
        );
        let e = edit(&|g| {
            replace(g, "x");
            let ds = g.new_dataset::<f64>().shape([1, 3]).create("x").unwrap();
            ds.write_raw(&[0.0, 1.0, 2.0]).unwrap();
        });
        assert!(e.contains("/Step#1/x has shape [1, 3]"), "{e}");
        let e = edit(&|g| {
            replace(g, "z");
            g.new_dataset_builder()
                .with_data(&[0i32, 1, 2])
                .create("z")
                .unwrap();
        });
        assert!(
            e.contains("/Step#1/z holds") && e.contains("not floating-point"),
            "{e}"
        );
        let e = edit(&|g| {
            replace(g, "pressure");
            g.new_dataset_builder()
                .with_data(&[0.0, f64::NAN, 0.0])
                .create("pressure")
                .unwrap();
        });
        assert!(e.contains("/Step#1/pressure[1] = NaN is not finite"), "{e}");
        let e = edit(&|g| {
            replace(g, "id");
            g.new_dataset_builder()
                .with_data(&[2i64, 3, 0])
                .create("id")
                .unwrap();
        });
        assert!(e.contains("particle id 0 appears twice"), "{e}");
        let e = edit(&|g| {
            replace(g, "kind");
            g.new_dataset_builder()
                .with_data(&[0i32, 7, 0])
                .create("kind")
                .unwrap();
        });
        assert!(e.contains("/Step#1/kind[1] = 7 is no kind"), "{e}");
    }

    #[test]
    fn an_interrupted_state_is_replaced_by_the_next_snapshot_on_the_grid() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.h5");
        small_run(&path, 10, 10);
        let (mut w, steps) = ArchiveWriter::open_append(&path).unwrap();
        assert_eq!(steps.len(), 2);
        let p = read_particles(&path, 1).unwrap();
        w.replace_last_step();
        w.write_step(0.02, 20, 1e-3, &p, |k| k == Kind::Fluid)
            .unwrap();
        w.truncate_steps(2).unwrap();
        drop(w);
        let c = inspect(&path).unwrap();
        assert_eq!(c.steps, vec![(0.0, 0, 3), (0.02, 20, 3)]);
    }
}
