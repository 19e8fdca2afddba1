use anyhow::{bail, Context};
use clap::Args;
use fvp::analysis::compare::{analyze, paper_filter, Manifest};
use std::io::Write;
use std::path::PathBuf;

#[derive(Args)]
pub struct AnalyzeArgs {
    /// A run folder (holding run.h5 from `fvp simulate`).
    pub dir: PathBuf,
    /// Experiment manifest (TOML) to compare with.
    #[arg(long)]
    pub experiment: Option<PathBuf>,
    /// Folder holding the manifest's data folders (default: ../shared/experiments).
    #[arg(long, default_value = "../shared/experiments")]
    pub data_dir: PathBuf,
}

pub fn run(a: AnalyzeArgs) -> anyhow::Result<()> {
    let h5 = a.dir.join("run.h5");
    if !h5.exists() {
        bail!(
            "{} not found: run `fvp simulate` into {} first",
            h5.display(),
            a.dir.display()
        );
    }
    let f = hdf5::File::open(&h5).with_context(|| format!("cannot open {}", h5.display()))?;
    let names = f
        .group("probes")
        .and_then(|g| g.member_names())
        .with_context(|| {
            format!(
                "{} holds no /probes: the case has no [[probe]]",
                h5.display()
            )
        })?;
    let mut probes = Vec::new();
    for n in names {
        let g = f.group(&format!("probes/{n}"))?;
        let rows = fvp::appendable::read_rows(&g, &["time", "value"])?;
        let units = g
            .attr("units")
            .and_then(|x| x.read_scalar::<hdf5::types::VarLenUnicode>())
            .map(|u| u.as_str().to_string())
            .unwrap_or_default();
        probes.push((n, units, rows[0].clone(), rows[1].clone()));
    }
    let manifest = match &a.experiment {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("cannot read {}", p.display()))?;
            let m: Manifest = toml::from_str(&text).map_err(|e| {
                anyhow::anyhow!(
                    "experiment manifest {}: {}",
                    p.display(),
                    e.to_string().trim().replace('\n', " ")
                )
            })?;
            Some(m)
        }
        None => None,
    };
    let res = analyze(
        &a.dir.display().to_string(),
        &probes,
        manifest.as_ref().map(|m| (m, a.data_dir.as_path())),
    )?;
    let json = a.dir.join("analysis.json");
    std::fs::write(&json, serde_json::to_string_pretty(&res)? + "\n")
        .with_context(|| format!("cannot write {}", json.display()))?;
    // The raw and filtered series side by side.
    let csv = a.dir.join("filtered.csv");
    let mut w = std::io::BufWriter::new(std::fs::File::create(&csv)?);
    if let Some((_, _, t, _)) = probes.first() {
        let filtered: Vec<Vec<f64>> = probes
            .iter()
            .map(|(_, _, t, v)| paper_filter(t).apply(t, v).map(|f| f.values))
            .collect::<Result<_, _>>()?;
        let head: Vec<String> = probes
            .iter()
            .flat_map(|(n, u, _, _)| [format!("{n}_{u}"), format!("{n}_filtered_{u}")])
            .collect();
        writeln!(w, "time_s,{}", head.join(","))?;
        for k in 0..t.len() {
            let mut line = format!("{:.7}", t[k]);
            for (j, (_, _, _, v)) in probes.iter().enumerate() {
                line.push_str(&format!(",{:.6e},{:.6e}", v[k], filtered[j][k]));
            }
            writeln!(w, "{line}")?;
        }
    }
    w.flush()?;
    println!(
        "analyze {}{}",
        a.dir.display(),
        res.experiment
            .as_ref()
            .map(|e| format!(" against {e}"))
            .unwrap_or_default()
    );
    for (n, p) in &res.probes {
        print!(
            "  {n}: peak raw {:.4e} {u} at {:.4} s, filtered {:.4e} {u} at {:.4} s; first rise {}; mean {:.4e} {u}",
            p.raw_peak,
            p.raw_peak_time_s,
            p.filtered_peak,
            p.filtered_peak_time_s,
            p.first_rise_time_s.map(|t| format!("{t:.4} s")).unwrap_or_else(|| "none".into()),
            p.time_average,
            u = p.units
        );
        if let Some(c) = &p.experiment {
            print!(
                "; vs experiment ({} trial(s), {:.3}-{:.3} s): RMS {:.4e} {u}, peak {:+.1} %, arrival {}",
                c.trials,
                c.window_s[0],
                c.window_s[1],
                c.rms_error_pa,
                100.0 * c.peak_error_rel,
                c.arrival_error_s.map(|e| format!("{e:+.4} s")).unwrap_or_else(|| "-".into()),
                u = p.units
            );
        }
        println!();
    }
    println!("  wrote {} and {}", json.display(), csv.display());
    Ok(())
}
