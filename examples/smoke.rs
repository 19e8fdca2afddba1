fn main() {
    let path = std::env::args().nth(1).unwrap();
    let (case, _) = fvp::case::Case::load(std::path::Path::new(&path)).unwrap();
    let t = std::time::Instant::now();
    let out = fvp::relax::relax(&case, |r, _s| {
        if r.step % 1000 == 0 || r.step < 3 {
            let p = &_s.scene.particles;
            let mut best = (0.0, 0usize);
            for i in 0..p.len() { if p.kind[i].is_fluid() { let v = p.vel[i]; let s = (v[0]*v[0]+v[1]*v[1]+v[2]*v[2]).sqrt(); if s > best.0 { best = (s, i); } } }
            let zs: Vec<f64> = (0..p.len()).filter(|&i| p.kind[i].is_fluid()).map(|i| p.pos[i][2]).collect();
            let zmax = zs.iter().cloned().fold(f64::MIN, f64::max);
            let zmin = zs.iter().cloned().fold(f64::MAX, f64::min);
            eprintln!("  vmax at {:?} v {:?} zmin {:.4} zmax {:.4}", p.pos[best.1], p.vel[best.1], zmin, zmax);
            eprintln!("fit {:.1} step {} t {:.4} it {} res {:.2e} ke {:.3e} vmax {:.4} unk {} aw {} out {}", fvp::relax::hydrostatic_fit(_s, 0.3048).fit_bottom_pa, r.step, r.time, r.pressure.iterations, r.pressure.residual, r.kinetic_energy, r.max_speed, r.unknowns, r.active_walls, r.outside);
        }
    }).unwrap();
    eprintln!("{:?} settled {} {} wall {:.2}s", out.hydrostatic, out.settled, out.stop_reason, t.elapsed().as_secs_f64());
    eprintln!("first {:?}", out.first_step);
    eprintln!("{:?}", out.sim.times);
}
