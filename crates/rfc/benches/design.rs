//! Design-time benchmark of the min-kappa RFC synthesis on the committed teams (no harness):
//!
//! ```text
//! OPENBLAS_NUM_THREADS=1 cargo bench -p rfc --features solver --bench design
//! OPENBLAS_NUM_THREADS=1 cargo bench -p rfc --features solver --bench design -- \
//!     --shape rectangle --mode generation --export /tmp/rectangle.problem.toml
//! ```
//!
//! For every shape (`--shape`, repeatable; default prototype, l_shape, rectangle) it runs
//! `rfc::design` with vertex generation (also for teams below the default's
//! `min_vertices`) and/or over all vertices at once (`--mode generation | all | both`,
//! default both), prints one table row per run (wall time,
//! solver time, solves, iterations, vertices and LMI blocks of the last solve, kappa, the relative
//! difference to the committed gain file's kappa, the verify verdict) and one
//! `RESULT key=value ...` line per run for scripts (tools/rfc_vs_cvxpy.py). Each run's
//! certificate is checked by `rfc::verify` over every vertex, and so is the committed gain
//! file. `--initial N`, `--add-per-round K` and `--drop-above X` override vertex
//! generation's first round (N vertices with all their blocks), growth per round and the
//! margin above which blocks are dropped before the last solve. `--export PATH` writes the design problem of the (single) shape as TOML:
//! `a`, `c`, `tau`, `margin` and `[[vertices]]` with `label`, `b`, `d` (row-major), and
//! the diagonal congruence scaling `rfc::solve` applies to every LMI block (`scale_*`).

use std::path::{Path, PathBuf};
use std::time::Instant;

use rfc::design::{DesignSettings, VertexGeneration, design};
use rfc::lmi::{self, Family};
use rfc::solve::block_scaling;
use rfc::{DesignProblem, GainFile, verify};
use serde::Serialize;

const SHAPES: [&str; 3] = ["prototype", "l_shape", "rectangle"];

#[derive(Serialize)]
struct ExportVertex {
    label: String,
    b: Vec<Vec<f64>>,
    d: Vec<Vec<f64>>,
    /// The diagonal congruence scaling `rfc::solve` applies to each of the vertex's blocks.
    scale_kyp: Vec<f64>,
    scale_c1: Vec<f64>,
    scale_c2: Vec<f64>,
    scale_sector: Vec<f64>,
}

#[derive(Serialize)]
struct Export {
    a: Vec<Vec<f64>>,
    c: Vec<Vec<f64>>,
    tau: [f64; 3],
    margin: f64,
    scale_qlower: Vec<f64>,
    scale_gain: Vec<f64>,
    vertices: Vec<ExportVertex>,
}

/// The scaling `D` of one block, as `rfc::solve::assemble` computes it.
fn scaling(p: &DesignProblem, fam: Family, vx: Option<&rfc::Vertex>) -> Vec<f64> {
    let (f0, coeffs) = lmi::affine_decomposition(fam, p, vx, p.margin);
    block_scaling(f0.nrows(), &coeffs, 6)
}

fn rows<const R: usize, const C: usize>(m: &nalgebra::SMatrix<f64, R, C>) -> Vec<Vec<f64>> {
    (0..R)
        .map(|i| (0..C).map(|j| m[(i, j)]).collect())
        .collect()
}

fn export(p: &DesignProblem, path: &Path) -> Result<(), String> {
    let e = Export {
        a: rows(&p.a),
        c: rows(&p.c),
        tau: p.tau,
        margin: p.margin,
        scale_qlower: scaling(p, Family::QLower, None),
        scale_gain: scaling(p, Family::Gain, None),
        vertices: p
            .vertices
            .iter()
            .map(|v| ExportVertex {
                label: v.label.clone(),
                b: rows(&v.b),
                d: rows(&v.d),
                scale_kyp: scaling(p, Family::Kyp, Some(v)),
                scale_c1: scaling(p, Family::C1, Some(v)),
                scale_c2: scaling(p, Family::C2, Some(v)),
                scale_sector: scaling(p, Family::Sector, Some(v)),
            })
            .collect(),
    };
    let text = toml::to_string(&e).map_err(|e| format!("serialising the problem: {e}"))?;
    std::fs::write(path, text).map_err(|e| format!("writing {}: {e}", path.display()))
}

struct Args {
    shapes: Vec<String>,
    generation: bool,
    all: bool,
    export: Option<PathBuf>,
    /// Vertex generation's first round and growth (default: the design's).
    initial: usize,
    add_per_round: usize,
    drop_above: f64,
}

fn parse_args() -> Result<Args, String> {
    let mut shapes = Vec::new();
    let (mut generation, mut all) = (true, true);
    let mut export = None;
    let VertexGeneration {
        mut initial,
        mut add_per_round,
        mut drop_above,
        ..
    } = VertexGeneration::default();
    let count = |flag: &str, v: Option<String>| -> Result<usize, String> {
        v.and_then(|v| v.parse().ok())
            .filter(|&n| n > 0)
            .ok_or(format!("{flag} needs a positive whole number"))
    };
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        match a.as_str() {
            // cargo bench passes --bench to harness-less benches
            "--bench" => {}
            "--shape" => {
                let s = it.next().ok_or("--shape needs a value")?;
                if !SHAPES.contains(&s.as_str()) {
                    return Err(format!("--shape {s}: expected one of {SHAPES:?}"));
                }
                shapes.push(s);
            }
            "--mode" => match it.next().as_deref() {
                Some("generation") => (generation, all) = (true, false),
                Some("all") => (generation, all) = (false, true),
                Some("both") => (generation, all) = (true, true),
                other => {
                    return Err(format!(
                        "--mode {other:?}: expected generation, all or both"
                    ));
                }
            },
            "--export" => export = Some(PathBuf::from(it.next().ok_or("--export needs a path")?)),
            "--initial" => initial = count("--initial", it.next())?,
            "--add-per-round" => add_per_round = count("--add-per-round", it.next())?,
            "--drop-above" => {
                drop_above = it
                    .next()
                    .and_then(|v| v.parse().ok())
                    .filter(|v: &f64| *v > 0.0)
                    .ok_or("--drop-above needs a positive number (inf: drop none)")?
            }
            other => return Err(format!("unknown argument {other:?}")),
        }
    }
    if shapes.is_empty() {
        shapes = SHAPES.iter().map(|s| s.to_string()).collect();
    }
    if export.is_some() && shapes.len() != 1 {
        return Err("--export needs exactly one --shape".into());
    }
    Ok(Args {
        shapes,
        generation,
        all,
        export,
        initial,
        add_per_round,
        drop_above,
    })
}

fn main() {
    let args = parse_args().unwrap_or_else(|e| {
        eprintln!("design bench: {e}");
        std::process::exit(2)
    });
    let config = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config");
    println!(
        "{:<10} {:>5} {:<18} {:>8} {:>8} {:>6} {:>6} {:>9} {:>12} {:>10} {:<8}",
        "shape",
        "verts",
        "method",
        "wall s",
        "solver s",
        "solves",
        "iters",
        "vtx/blks",
        "kappa",
        "vs file",
        "verify"
    );
    let mut failed = false;
    for shape in &args.shapes {
        let cfg = config.join(format!("{shape}.toml"));
        let team = team::Team::load(&cfg)
            .unwrap_or_else(|e| panic!("{}: {e}", cfg.display()))
            .team;
        let problem = DesignProblem::for_team(&team);
        if let Some(path) = &args.export {
            export(&problem, path).unwrap_or_else(|e| panic!("{e}"));
        }
        let gains_path = config.join(format!("{shape}.gains.toml"));
        let committed = GainFile::load(&gains_path).unwrap_or_else(|e| panic!("{e}"));
        let committed_ok = verify(&problem, &committed).passed();
        if !committed_ok {
            eprintln!(
                "{}: the committed gain file does NOT verify",
                gains_path.display()
            );
            failed = true;
        }
        let modes = [(args.generation, true), (args.all, false)];
        for (_, vg) in modes.iter().filter(|(on, _)| *on) {
            // generation mode: vertex generation for every team, also below the default's
            // `min_vertices`, so the bench shows where it pays
            let set = DesignSettings {
                vertex_generation: vg.then(|| VertexGeneration {
                    min_vertices: 1,
                    initial: args.initial,
                    add_per_round: args.add_per_round,
                    drop_above: args.drop_above,
                    ..VertexGeneration::default()
                }),
                ..DesignSettings::default()
            };
            let t0 = Instant::now();
            let out = design(&problem, &set);
            let wall = t0.elapsed().as_secs_f64();
            match out {
                Ok(o) => {
                    let g = &o.gains;
                    let rel = g.kappa / committed.kappa - 1.0;
                    let ok = verify(&problem, g).passed();
                    failed |= !ok;
                    println!(
                        "{:<10} {:>5} {:<18} {:>8.2} {:>8.2} {:>6} {:>6} {:>9} {:>12.4} {:>+10.2e} {:<8}",
                        shape,
                        problem.vertices.len(),
                        o.method.to_string(),
                        wall,
                        g.solver.solve_time_s,
                        o.attempts.len(),
                        g.solver.total_iterations,
                        format!("{}/{}", o.active_vertices, o.active_blocks),
                        g.kappa,
                        rel,
                        if ok { "VALID" } else { "REJECTED" }
                    );
                    println!(
                        "RESULT shape={shape} method={} wall_s={wall:.3} solver_s={:.3} solves={} iterations={} active={} blocks={} vertices={} kappa={:.9} committed_kappa={:.9} committed_verifies={committed_ok} verify={ok}",
                        o.method.to_string().replace(' ', "-"),
                        g.solver.solve_time_s,
                        o.attempts.len(),
                        g.solver.total_iterations,
                        o.active_vertices,
                        o.active_blocks,
                        problem.vertices.len(),
                        g.kappa,
                        committed.kappa
                    );
                    let df = (g.f - committed.f).norm() / committed.f.norm();
                    let dg = (g.g - committed.g).norm() / committed.g.norm();
                    println!(
                        "    F differs from the committed file by {df:.2e}, G by {dg:.2e} (relative Frobenius)"
                    );
                    for a in &o.attempts {
                        println!("    {a}");
                    }
                }
                Err(e) => {
                    failed = true;
                    println!("{shape:<10} design failed after {wall:.2} s: {e}");
                }
            }
        }
    }
    if failed {
        std::process::exit(1);
    }
}
