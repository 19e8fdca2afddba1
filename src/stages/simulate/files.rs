//! What a run writes as it goes — run.h5 (snapshots, `/probes`, `/series`) and probes.csv — and the
//! order that keeps them consistent whatever stops the run (docs/architecture.md, "Run archive").
//!
//! Rows are buffered in memory and written at checkpoints: first probes.csv and every series up to
//! the step, then (at a snapshot) the snapshot, linked in when complete; to run.h5, then in the same
//! order to its backup run.h5.bak (src/io/backup.rs: a kill inside an HDF5 write can leave that file
//! unreadable, never both). A complete `/Step#N` therefore
//! always has its rows on disk; rows past the last complete snapshot are from a checkpoint an
//! interruption cut short, and readers and `--resume` cut every dataset back to that snapshot. Before
//! each checkpoint the free space is compared with what the checkpoint writes: a disk too full stops
//! the run there, before a write can fail half-way (which leaves an HDF5 file unreadable).

use super::SimulateError;
use crate::engine::scene::{Kind, Particles};
use crate::engine::time_step::StepReport;
use crate::io::archive::{create_probe_series, ArchiveWriter, Provenance, RunCounts, StepInfo};
use crate::io::backup::{self, Recovery, Writing};
use crate::io::hdf::{io_error, ArchiveError};
use crate::io::series::{AppendableSeries, SeriesOptions};
use crate::probes::Probe;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// The per-step diagnostics of `/series`, with their units.
pub const DIAGNOSTICS: [(&str, &str); 7] = [
    ("time", "s"),
    ("dt", "s"),
    ("solver_iterations", "1"),
    ("solver_residual", "1"),
    ("kinetic_energy", "J"),
    ("max_speed", "m/s"),
    ("active_walls", "1"),
];

/// Rows buffered before a checkpoint without a snapshot writes them (the memory of a run with a long
/// snapshot interval stays bounded).
pub const MAX_PENDING_ROWS: usize = 4096;

/// Room kept free beyond a checkpoint's own bytes: the archive's metadata, run.xdmf, simulate.json.
const SPARE_BYTES: u64 = 256 * 1024;

/// The particles a snapshot holds (the walls are in `/static`).
pub fn moving(k: Kind) -> bool {
    k == Kind::Fluid || k == Kind::Gate
}

/// The open files of a run: run.h5 and its backup (src/io/backup.rs), each changed in turn, and
/// probes.csv.
pub struct RunFiles {
    pub h5: PathBuf,
    main: ArchiveCopy,
    backup: ArchiveCopy,
    csv: Option<BufWriter<File>>,
    csv_path: PathBuf,
    /// Bytes of probes.csv up to the last checkpoint, and written since.
    csv_committed: u64,
    csv_pending: u64,
    /// The step of the last snapshot written.
    pub last_snapshot_step: u64,
}

/// A snapshot to write: time, step, dt, the particles, the warm-start pressures and the run's counts.
pub type Snapshot<'a> = (f64, u64, f64, &'a Particles, &'a [f64], RunCounts);

/// One copy of the archive and the series open in it.
struct ArchiveCopy {
    path: PathBuf,
    w: ArchiveWriter,
    probes: Vec<AppendableSeries>,
    diag: AppendableSeries,
}

impl ArchiveCopy {
    /// Creates the copy: header, walls, the first snapshot, empty series.
    fn create(
        path: &Path,
        case: &crate::case::Case,
        case_text: &str,
        prov: &Provenance,
        particles: &Particles,
        probes: &[Probe],
    ) -> Result<ArchiveCopy, SimulateError> {
        let mut w = ArchiveWriter::create(path, "fvp-run", case.dimension.into(), case_text, prov)?;
        w.write_static(particles, false)?;
        w.write_step(0.0, 0, 0.0, particles, moving)?;
        let probes = probes
            .iter()
            .map(|p| create_probe_series(w.file(), p, &series_opts()))
            .collect::<Result<Vec<_>, _>>()?;
        let g = w
            .file()
            .create_group("series")
            .map_err(|e| ArchiveError::hdf5(&path.display().to_string(), &e))?;
        let diag = AppendableSeries::create(&g, &DIAGNOSTICS, &series_opts())?;
        Ok(ArchiveCopy {
            path: path.to_path_buf(),
            w,
            probes,
            diag,
        })
    }

    /// Opens a copy to continue it, with the complete snapshots it holds (see
    /// [`ArchiveWriter::open_append`]).
    fn open(path: &Path, probes: &[Probe]) -> Result<(ArchiveCopy, Vec<StepInfo>), SimulateError> {
        let (w, steps) = ArchiveWriter::open_append(path)?;
        let hdf = |e| ArchiveError::hdf5(&path.display().to_string(), &e);
        let mut series = Vec::with_capacity(probes.len());
        for p in probes {
            let g = w
                .file()
                .group(&format!("probes/{}", p.name()))
                .map_err(hdf)?;
            series.push(AppendableSeries::open(
                &g,
                &["time", "value"],
                &series_opts(),
            )?);
        }
        let names: Vec<&str> = DIAGNOSTICS.iter().map(|c| c.0).collect();
        let g = w.file().group("series").map_err(hdf)?;
        let diag = AppendableSeries::open(&g, &names, &series_opts())?;
        let copy = ArchiveCopy {
            path: path.to_path_buf(),
            w,
            probes: series,
            diag,
        };
        Ok((copy, steps))
    }

    fn record(&mut self, rep: &StepReport, values: &[f64]) -> Result<(), SimulateError> {
        for (s, v) in self.probes.iter_mut().zip(values) {
            s.append(&[rep.time, *v])?;
        }
        self.diag.append(&[
            rep.time,
            rep.dt,
            rep.pressure.iterations as f64,
            rep.pressure.residual,
            rep.kinetic_energy,
            rep.max_speed,
            rep.active_walls as f64,
        ])?;
        Ok(())
    }

    /// Writes the buffered rows, then the snapshot; the copy is marked as being written until both
    /// are flushed.
    fn write(&mut self, snapshot: Option<Snapshot>) -> Result<(), SimulateError> {
        let writing = Writing::begin(&self.path)?;
        for s in &mut self.probes {
            s.flush()?;
        }
        self.diag.flush()?;
        if let Some((time, step, dt, p, previous, counts)) = snapshot {
            self.w
                .write_checkpoint(time, step, dt, p, moving, previous, counts)?;
        }
        Ok(writing.done()?)
    }

    fn discard_pending(&mut self) {
        for s in &mut self.probes {
            s.discard_pending();
        }
        self.diag.discard_pending();
    }
}

/// The snapshot a resumed run restarts from (the last consistent one on the grid) and the last
/// consistent one: complete, with its rows in every series, ending at its time.
fn restart_index(
    h5: &Path,
    copy: &ArchiveCopy,
    steps: &[StepInfo],
    on_grid: impl Fn(usize, f64) -> bool,
) -> Result<(usize, usize), SimulateError> {
    let rows = copy
        .probes
        .iter()
        .map(AppendableSeries::len)
        .chain(std::iter::once(copy.diag.len()))
        .min()
        .unwrap_or(0);
    let times = crate::io::series::read_rows(copy.diag.group(), &["time"])?.remove(0);
    let consistent = |&(t, s, _): &StepInfo| {
        let s = s.max(0) as usize;
        s <= rows && (s == 0 || times.get(s - 1) == Some(&t))
    };
    let none = || SimulateError::Resume {
        path: h5.display().to_string(),
        why: "it holds no complete snapshot".into(),
    };
    let last = steps.iter().rposition(consistent).ok_or_else(none)?;
    let index = (0..=last)
        .rev()
        .find(|&k| consistent(&steps[k]) && on_grid(k, steps[k].0))
        .ok_or_else(none)?;
    Ok((index, last))
}

/// Makes the backup of `h5` again from it and opens it.
fn open_backup(h5: &Path, probes: &[Probe]) -> Result<ArchiveCopy, SimulateError> {
    let bak = backup::backup_of(h5);
    backup::copy_over(h5, &bak)?;
    let writing = Writing::begin(&bak)?;
    let (copy, _) = ArchiveCopy::open(&bak, probes)?;
    writing.done()?;
    Ok(copy)
}

/// Where a resumed run restarts: the snapshot, its state and the rows kept before it.
pub struct Restart {
    pub index: usize,
    pub time: f64,
    pub step: u64,
    /// Every probe's (time, value) rows up to the restart.
    pub probe_rows: Vec<Vec<(f64, f64)>>,
    /// The `/series` columns up to the restart, in [`DIAGNOSTICS`] order.
    pub diagnostics: Vec<Vec<f64>>,
}

fn series_opts() -> SeriesOptions {
    SeriesOptions {
        // The stage decides when rows are written (at checkpoints).
        max_buffered_rows: 0,
        ..SeriesOptions::default()
    }
}

fn csv_header(probes: &[Probe]) -> String {
    crate::io::csv::header(
        probes
            .iter()
            .map(|p| format!("{}_{}", p.name(), p.units().replace('/', "p"))),
    )
}

impl RunFiles {
    /// Creates run.h5 (header, walls, the first snapshot, empty series), its backup, and probes.csv
    /// (its header).
    pub fn create(
        dir: &Path,
        case: &crate::case::Case,
        case_text: &str,
        prov: &Provenance,
        particles: &Particles,
        probes: &[Probe],
    ) -> Result<RunFiles, SimulateError> {
        let h5 = dir.join("run.h5");
        backup::discard(&h5)?;
        let writing = Writing::begin(&h5)?;
        let main = ArchiveCopy::create(&h5, case, case_text, prov, particles, probes)?;
        writing.done()?;
        let backup = open_backup(&h5, probes)?;
        let mut files = RunFiles {
            h5,
            main,
            backup,
            csv: None,
            csv_path: dir.join("probes.csv"),
            csv_committed: 0,
            csv_pending: 0,
            last_snapshot_step: 0,
        };
        files.write_csv(&csv_header(probes))?;
        Ok(files)
    }

    /// Reopens the run.h5 of `dir` to continue it from its last consistent snapshot on the snapshot
    /// grid (a complete one whose rows every series holds, and for which `on_grid(index, time)`: a
    /// state written at an interruption or at the end is not, and the steps after the grid point
    /// before it are computed again, to the same bits). `check` sees the restart (its index and step)
    /// and the time of the last consistent snapshot before anything is changed (a refused resume
    /// leaves the folder as it was). Then later snapshots and rows are cut away and probes.csv is
    /// written again from `/probes`.
    pub fn reopen(
        dir: &Path,
        probes: &[Probe],
        on_grid: impl Fn(usize, f64) -> bool,
        check: impl FnOnce(usize, &StepInfo, f64) -> Result<(), SimulateError>,
    ) -> Result<(RunFiles, Restart), SimulateError> {
        let h5 = dir.join("run.h5");
        if backup::recover(&h5)? == Recovery::Restored {
            eprintln!(
                "warning: {} was cut short inside a write when its run stopped; it was restored from \
                 its backup, one checkpoint behind at most",
                h5.display()
            );
        }
        let writing = Writing::begin(&h5)?;
        let (mut main, steps) = ArchiveCopy::open(&h5, probes)?;
        let (index, last) = restart_index(&h5, &main, &steps, on_grid)?;
        if let Err(e) = check(index, &steps[index], steps[last].0) {
            // Refused before anything was cut: run.h5 stays as it was, and needs no backup.
            drop(main);
            writing.done()?;
            backup::discard(&h5)?;
            return Err(e);
        }
        let (time, step) = (steps[index].0, steps[index].1.max(0) as u64);
        main.w.truncate_steps(index + 1)?;
        let mut probe_rows = Vec::with_capacity(main.probes.len());
        for s in &mut main.probes {
            s.truncate(step as usize)?;
            let cols = crate::io::series::read_rows(s.group(), &["time", "value"])?;
            probe_rows.push(
                cols[0]
                    .iter()
                    .copied()
                    .zip(cols[1].iter().copied())
                    .collect(),
            );
        }
        main.diag.truncate(step as usize)?;
        let names: Vec<&str> = DIAGNOSTICS.iter().map(|c| c.0).collect();
        let diagnostics = crate::io::series::read_rows(main.diag.group(), &names)?;
        writing.done()?;
        let backup = open_backup(&h5, probes)?;
        let mut files = RunFiles {
            h5,
            main,
            backup,
            csv: None,
            csv_path: dir.join("probes.csv"),
            csv_committed: 0,
            csv_pending: 0,
            last_snapshot_step: step,
        };
        files.rewrite_csv(probes, &probe_rows)?;
        let restart = Restart {
            index,
            time,
            step,
            probe_rows,
            diagnostics,
        };
        Ok((files, restart))
    }

    /// probes.csv from the rows kept: the header and one line per step.
    fn rewrite_csv(
        &mut self,
        probes: &[Probe],
        rows: &[Vec<(f64, f64)>],
    ) -> Result<(), SimulateError> {
        let mut text = csv_header(probes);
        let n = rows.iter().map(Vec::len).min().unwrap_or(0);
        for k in 0..n {
            let t = rows.first().map_or(0.0, |r| r[k].0);
            text.push_str(&crate::io::csv::line(t, rows.iter().map(|r| r[k].1)));
        }
        self.write_csv(&text)
    }

    /// Creates probes.csv with `text` and keeps it open for appending.
    fn write_csv(&mut self, text: &str) -> Result<(), SimulateError> {
        let io = |e: std::io::Error| SimulateError::from(io_error(&self.csv_path, &e, true));
        let mut f = File::create(&self.csv_path).map_err(io)?;
        f.write_all(text.as_bytes())
            .and_then(|_| f.flush())
            .map_err(io)?;
        self.csv_committed = text.len() as u64;
        self.csv_pending = 0;
        self.csv = Some(BufWriter::new(f));
        Ok(())
    }

    /// Buffers the rows of one step: every probe, the diagnostics, probes.csv's line.
    pub fn record(&mut self, rep: &StepReport, values: &[f64]) -> Result<(), SimulateError> {
        self.main.record(rep, values)?;
        self.backup.record(rep, values)?;
        let line = crate::io::csv::line(rep.time, values.iter().copied());
        self.csv_pending += line.len() as u64;
        let path = &self.csv_path;
        let csv = self
            .csv
            .as_mut()
            .expect("probes.csv is open while the run goes");
        csv.write_all(line.as_bytes())
            .map_err(|e| SimulateError::from(io_error(path, &e, true)))
    }

    /// Rows waiting for the next checkpoint.
    pub fn pending_rows(&self) -> usize {
        self.main.diag.pending_rows()
    }

    /// Writes every buffered row and, when `snapshot` gives the state at `(time, step, dt)`, the
    /// snapshot after them, to run.h5 and then to its backup; refused with [`SimulateError::DiskFull`]
    /// when the disk has not room for both.
    pub fn checkpoint(&mut self, snapshot: Option<Snapshot>) -> Result<(), SimulateError> {
        let snapshot_bytes = snapshot.map_or(0, |(.., p, _, _)| {
            let n = (0..p.len()).filter(|&i| moving(p.kind[i])).count() as u64;
            // x, y, z, 3 velocities, pressure, id (8 bytes each), kind (4), the restart state of every
            // particle (id, pressure, previous pressure: 24) and the group's metadata.
            68 * n + 24 * p.len() as u64 + 32 * 1024
        });
        self.ensure_room(snapshot_bytes)?;
        let path = &self.csv_path;
        if let Some(csv) = self.csv.as_mut() {
            csv.flush()
                .map_err(|e| SimulateError::from(io_error(path, &e, true)))?;
        }
        self.csv_committed += self.csv_pending;
        self.csv_pending = 0;
        self.main.write(snapshot)?;
        self.backup.write(snapshot)?;
        if let Some((_, step, ..)) = snapshot {
            self.last_snapshot_step = step;
        }
        Ok(())
    }

    /// What the next checkpoint writes, bounded above: to each copy the buffered rows, the chunks the
    /// series grow by (8 KiB per column and 1024 rows, and their index) and the snapshot; the csv
    /// lines, and [`SPARE_BYTES`].
    fn checkpoint_bytes(&self, snapshot_bytes: u64) -> u64 {
        let chunk_rows = SeriesOptions::default().chunk_rows as u64;
        let rows = self.pending_rows() as u64;
        let columns = (2 * self.main.probes.len() + DIAGNOSTICS.len()) as u64;
        let before = self.main.diag.flushed_len() as u64;
        let new_chunks = (before + rows).div_ceil(chunk_rows) - before.div_ceil(chunk_rows) + 1;
        let series = columns * (rows * 8 + new_chunks * (8 * chunk_rows + 4096));
        2 * (series + snapshot_bytes) + self.csv_pending + SPARE_BYTES
    }

    fn ensure_room(&self, snapshot_bytes: u64) -> Result<(), SimulateError> {
        let need = self.checkpoint_bytes(snapshot_bytes);
        match free_bytes(self.h5.parent().unwrap_or(Path::new("."))) {
            Some(free) if free < need => Err(SimulateError::DiskFull {
                path: self.h5.display().to_string(),
                detail: format!(
                    "{} KiB free, the next checkpoint needs about {} KiB",
                    free / 1024,
                    need.div_ceil(1024)
                ),
            }),
            _ => Ok(()),
        }
    }

    /// Forgets the rows since the last checkpoint and cuts probes.csv back to it (a run stopped by a
    /// full disk writes nothing more).
    pub fn discard_pending(&mut self) {
        self.main.discard_pending();
        self.backup.discard_pending();
        if let Some(csv) = self.csv.take() {
            let (f, _) = csv.into_parts();
            let _ = f.set_len(self.csv_committed);
        }
        self.csv_pending = 0;
    }

    /// Closes every file (after a last checkpoint) and removes the backup, no longer needed once
    /// run.h5 is closed; returns the number of snapshots.
    pub fn close(mut self) -> Result<usize, SimulateError> {
        let path = self.csv_path.clone();
        if let Some(mut csv) = self.csv.take() {
            csv.flush()
                .map_err(|e| SimulateError::from(io_error(&path, &e, true)))?;
        }
        let snapshots = self.main.w.steps_written();
        let h5 = self.h5.clone();
        drop(self);
        backup::discard(&h5)?;
        Ok(snapshots)
    }
}

/// Free bytes for an unprivileged writer on the file system of `dir` (statvfs); None where unknown.
pub fn free_bytes(dir: &Path) -> Option<u64> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(dir.as_os_str().as_bytes()).ok()?;
    let mut s = std::mem::MaybeUninit::<libc::statvfs>::uninit();
    // SAFETY: `c` is a NUL-terminated path and `s` a buffer of the size statvfs writes.
    let rc = unsafe { libc::statvfs(c.as_ptr(), s.as_mut_ptr()) };
    if rc != 0 {
        return None;
    }
    // SAFETY: statvfs returned 0, so it filled `s`.
    let s = unsafe { s.assume_init() };
    #[allow(clippy::unnecessary_cast)] // the fields are narrower than u64 on 32-bit targets
    Some(s.f_bavail as u64 * s.f_frsize as u64)
}
