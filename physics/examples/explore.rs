use csm_physics::single_particle::*;
fn main() {
    // f64 error map versus multiprecision reference, worst over gamma, per (l, y).
    let gammas = [
        0.0, 1e-6, 0.1, 0.3, 0.5, 0.6, 0.8, 0.9, 0.97, 0.99, 0.999, 0.999999,
    ];
    let ys: Vec<f64> = (0..60)
        .map(|i| 10f64.powf(-1.0 + 5.0 * i as f64 / 59.0))
        .collect();
    let lmax = 23;
    for &y in &ys {
        let mut worst = vec![0.0f64; lmax + 1];
        for &g in &gammas {
            let f = eval_f64(g, y, lmax);
            let m = eval_mp(g, y, lmax, 400);
            for (a, b) in f.iter().zip(&m) {
                for (u, v) in [
                    (a.a_l0, b.a_l0),
                    (a.a_l1, b.a_l1),
                    (a.a_l2, b.a_l2),
                    (a.b_l2, b.b_l2),
                ] {
                    let e = ((u - v) / v).abs();
                    let e = if e.is_nan() { 1.0 } else { e };
                    worst[a.l] = worst[a.l].max(e);
                }
            }
        }
        let firstok = (1..=lmax).find(|&l| worst[l] > 1e-13).unwrap_or(99);
        println!(
            "y={y:10.4} first l with err>1e-13: {firstok:3}  errs l=1,4,8,12,16,20,23: {:.1e} {:.1e} {:.1e} {:.1e} {:.1e} {:.1e} {:.1e}",
            worst[1], worst[4], worst[8], worst[12], worst[16], worst[20], worst[23]
        );
    }
}
