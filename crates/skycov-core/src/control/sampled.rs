//! The exact sampled closed loop of a continuous plant under a discrete MIMO controller, and the
//! builder of that controller from SISO blocks.

use super::closed_loop::ClosedLoop;
use super::intersample::{MirrorWindow, Window};
use super::StateSpace;
use crate::error::Result;
use crate::math::expm::expm;

/// Continuous actuator plant: x' = A x + B u (u: `ni` held commands), correction = corr·x.
pub(super) struct Plant {
    pub(super) np: usize,
    pub(super) ni: usize,
    pub(super) a: Vec<f64>,
    pub(super) b: Vec<f64>,
    pub(super) corr: Vec<f64>,
}

/// Discrete MIMO controller x' = A x + B v, u = C x + D v (row-major), v = [measurement,
/// sensors…], u the plant commands.
pub(super) struct Mimo {
    n: usize,
    nin: usize,
    a: Vec<f64>,
    b: Vec<f64>,
    c: Vec<f64>,
    d: Vec<f64>,
}

/// A signal of a controller under construction, linear in its states (`x`) and inputs (`v`).
#[derive(Clone, Debug, Default)]
pub(super) struct Sig {
    x: Vec<f64>,
    v: Vec<f64>,
}

impl Sig {
    pub(super) fn scaled(&self, k: f64) -> Sig {
        Sig {
            x: self.x.iter().map(|a| a * k).collect(),
            v: self.v.iter().map(|a| a * k).collect(),
        }
    }
    pub(super) fn plus(&self, o: &Sig) -> Sig {
        let add = |a: &[f64], b: &[f64]| -> Vec<f64> {
            (0..a.len().max(b.len()))
                .map(|i| a.get(i).copied().unwrap_or(0.0) + b.get(i).copied().unwrap_or(0.0))
                .collect()
        };
        Sig {
            x: add(&self.x, &o.x),
            v: add(&self.v, &o.v),
        }
    }
    fn add_state(&mut self, i: usize, k: f64) {
        if self.x.len() <= i {
            self.x.resize(i + 1, 0.0);
        }
        self.x[i] += k;
    }
}

/// Builds one MIMO realisation from SISO blocks sharing their inputs, so that a controller
/// feeding several commands (the instrument's C in a cascaded handover) has one set of states
/// (duplicated integrators would add spurious neutral modes at z = 1).
pub(super) struct MimoBuilder {
    nin: usize,
    /// next-state expression of each state
    next: Vec<Sig>,
}

impl MimoBuilder {
    pub(super) fn new(nin: usize) -> Self {
        MimoBuilder {
            nin,
            next: Vec::new(),
        }
    }
    pub(super) fn input(&self, k: usize) -> Sig {
        let mut v = vec![0.0; self.nin];
        v[k] = 1.0;
        Sig { x: Vec::new(), v }
    }
    /// Output of the SISO `ss` driven by `inp`.
    pub(super) fn siso(&mut self, ss: &StateSpace, inp: &Sig) -> Sig {
        let base = self.next.len();
        for r in 0..ss.n {
            let mut row = inp.scaled(ss.b[r]);
            for k in 0..ss.n {
                row.add_state(base + k, ss.a[r * ss.n + k]);
            }
            self.next.push(row);
        }
        let mut out = inp.scaled(ss.d);
        for k in 0..ss.n {
            out.add_state(base + k, ss.c[k]);
        }
        out
    }
    /// `inp` delayed by `frames` frames.
    pub(super) fn delay(&mut self, inp: &Sig, frames: usize) -> Sig {
        let mut cur = inp.clone();
        for _ in 0..frames {
            let i = self.next.len();
            self.next.push(cur);
            cur = Sig::default();
            cur.add_state(i, 1.0);
        }
        cur
    }
    pub(super) fn finish(self, outputs: &[Sig], nin: usize) -> Mimo {
        let n = self.next.len();
        let get = |v: &[f64], i: usize| v.get(i).copied().unwrap_or(0.0);
        let mut m = Mimo {
            n,
            nin,
            a: vec![0.0; n * n],
            b: vec![0.0; n * nin],
            c: vec![0.0; outputs.len() * n],
            d: vec![0.0; outputs.len() * nin],
        };
        for (i, row) in self.next.iter().enumerate() {
            for j in 0..n {
                m.a[i * n + j] = get(&row.x, j);
            }
            for k in 0..nin {
                m.b[i * nin + k] = get(&row.v, k);
            }
        }
        for (o, sig) in outputs.iter().enumerate() {
            for j in 0..n {
                m.c[o * n + j] = get(&sig.x, j);
            }
            for k in 0..nin {
                m.d[o * nin + k] = get(&sig.v, k);
            }
        }
        m
    }
}

/// Exact sampled closed loop of a continuous plant driven by a discrete MIMO controller through
/// zero-order holds delayed by τ, seen by a sensor integrating the correction over each frame.
/// With τ = n_d T + τ_f, the command of frame k is held from kT + τ: over [kT, kT + τ_f) the plant
/// sees u_{k−n_d−1}, then u_{k−n_d}. Sub-interval maps come from the exponential of the
/// augmented matrix [[A, B, 0], [0, 0, 0], [corr, 0, 0]] [Van Loan 1978]. State
/// S = [x (np), z (∫ correction over the last frame), controller state, per command: history
/// u_{k−1} … u_{k−n_d−1}]; the controller reads v = [e, sensor rows · x sampled at frame times],
/// and the exogenous input w = φ̄ + η enters through e = w − z/T.
pub(super) fn sampled_closed_loop(
    plant: &Plant,
    ctrl: &Mimo,
    sensors: &[Vec<f64>],
    t: f64,
    tau: f64,
) -> Result<ClosedLoop> {
    debug_assert_eq!(ctrl.c.len(), plant.ni * ctrl.n);
    debug_assert_eq!(ctrl.nin, 1 + sensors.len());
    let nd = (tau / t + 1e-12).floor() as usize;
    let tf = (tau - nd as f64 * t).max(0.0);
    let map = FrameMap::new(plant, t, tf);
    let lay = Layout::new(plant, ctrl, nd);
    let n = lay.n;
    let mut a = vec![0.0; n * n];
    let mut b = vec![0.0; n];
    let vrows = controller_inputs(&lay, sensors, t);
    controller_update(&lay, ctrl, &vrows, &mut a, &mut b);
    let (old_rows, new_rows) = commands(&lay, ctrl, &vrows, &mut a, &mut b);
    plant_update(&lay, &map, &old_rows, &new_rows, &mut a, &mut b);
    let mut corr = vec![0.0; n];
    corr[lay.iz] = 1.0 / t;
    // the frame after a step: [x(0); u_old] and u_new as forms over [S; w]
    let form = |r: &[f64], d: f64| -> Vec<f64> { r.iter().copied().chain([d]).collect() };
    let mut la: Vec<Vec<f64>> = (0..lay.np)
        .map(|i| {
            let mut f = vec![0.0; n + 1];
            f[i] = 1.0;
            f
        })
        .collect();
    la.extend(old_rows.iter().map(|r| form(r, 0.0)));
    let lnew = new_rows.iter().map(|(r, d)| form(r, *d)).collect();
    let window = Window::Mirror(MirrorWindow {
        np: plant.np,
        ni: plant.ni,
        a: plant.a.clone(),
        b: plant.b.clone(),
        corr: plant.corr.clone(),
        t,
        tf,
        la,
        lnew,
    });
    Ok(ClosedLoop {
        n,
        a,
        b,
        corr,
        u_slot: lay.hist(0),
        window,
        neutral: 0,
        slowest_seen: f64::INFINITY,
    })
}

/// One frame of the plant under held commands, from the exponentials of the augmented matrix
/// over the two sub-intervals a = [kT, kT + τ_f) and b = [kT + τ_f, (k+1)T): Φ (state), Γ_old
/// (the command held over a), Ψ, Λ_old (the integrated correction); Γ_new, Λ_new are read
/// from `eb`.
struct FrameMap {
    np: usize,
    na: usize,
    eb: Vec<f64>,
    phi: Vec<f64>,
    g_old: Vec<f64>,
    psi: Vec<f64>,
    l_old: Vec<f64>,
}

impl FrameMap {
    fn new(plant: &Plant, t: f64, tf: f64) -> Self {
        let (np, ni) = (plant.np, plant.ni);
        let na = np + ni + 1;
        let seg = |h: f64| -> Vec<f64> {
            let mut m = vec![0.0; na * na];
            for i in 0..np {
                for j in 0..np {
                    m[i * na + j] = plant.a[i * np + j] * h;
                }
                for j in 0..ni {
                    m[i * na + np + j] = plant.b[i * ni + j] * h;
                }
                m[(na - 1) * na + i] = plant.corr[i] * h;
            }
            expm(&m, na)
        };
        let (ea, eb) = (seg(tf), seg(t - tf));
        // blocks of an augmented exponential: Φ = E[0..np, 0..np], Γ = E[0..np, np..np+ni],
        // Ψ = E[last, 0..np], Λ = E[last, np..np+ni]
        let phi_of = |e: &[f64], i: usize, j: usize| e[i * na + j];
        let gam_of = |e: &[f64], i: usize, j: usize| e[i * na + np + j];
        let psi_of = |e: &[f64], j: usize| e[(na - 1) * na + j];
        let lam_of = |e: &[f64], j: usize| e[(na - 1) * na + np + j];
        // frame map: Φ = Φb Φa, Γ_old = Φb Γa, Γ_new = Γb, Ψ = Ψa + Ψb Φa, Λ_old = Λa + Ψb Γa, Λ_new = Λb
        let mut phi = vec![0.0; np * np];
        let mut g_old = vec![0.0; np * ni];
        let mut psi = vec![0.0; np];
        let mut l_old = vec![0.0; ni];
        for i in 0..np {
            for j in 0..np {
                phi[i * np + j] = (0..np).map(|k| phi_of(&eb, i, k) * phi_of(&ea, k, j)).sum();
            }
            for j in 0..ni {
                g_old[i * ni + j] = (0..np).map(|k| phi_of(&eb, i, k) * gam_of(&ea, k, j)).sum();
            }
            psi[i] = psi_of(&ea, i) + (0..np).map(|k| psi_of(&eb, k) * phi_of(&ea, k, i)).sum::<f64>();
        }
        for j in 0..ni {
            l_old[j] = lam_of(&ea, j) + (0..np).map(|k| psi_of(&eb, k) * gam_of(&ea, k, j)).sum::<f64>();
        }
        FrameMap {
            np,
            na,
            eb,
            phi,
            g_old,
            psi,
            l_old,
        }
    }
    /// Γ_new[i, j] = Γb.
    fn gam_new(&self, i: usize, j: usize) -> f64 {
        self.eb[i * self.na + self.np + j]
    }
    /// Λ_new[j] = Λb.
    fn lam_new(&self, j: usize) -> f64 {
        self.eb[(self.na - 1) * self.na + self.np + j]
    }
}

/// Where each part of the closed-loop state S lives: x at 0..np, z at `iz`, the controller at
/// `ic`..`ic + nc`, command j's history (nh = n_d + 1 values) from `hist(j)`.
struct Layout {
    np: usize,
    ni: usize,
    nd: usize,
    nh: usize,
    iz: usize,
    ic: usize,
    nc: usize,
    n: usize,
}

impl Layout {
    fn new(plant: &Plant, ctrl: &Mimo, nd: usize) -> Self {
        let (np, ni) = (plant.np, plant.ni);
        let nh = nd + 1;
        let nc = ctrl.n;
        Layout {
            np,
            ni,
            nd,
            nh,
            iz: np,
            ic: np + 1,
            nc,
            n: np + 1 + nc + ni * nh,
        }
    }
    fn hist(&self, j: usize) -> usize {
        self.ic + self.nc + j * self.nh
    }
}

/// A linear expression over S with its coefficient on the exogenous input w.
type Row = (Vec<f64>, f64);

/// The controller's inputs as rows over S: e = w − z/T, then sensor rows · x.
fn controller_inputs(lay: &Layout, sensors: &[Vec<f64>], t: f64) -> Vec<Row> {
    let n = lay.n;
    let mut vrows: Vec<Row> = Vec::with_capacity(1 + sensors.len());
    let mut erow = vec![0.0; n];
    erow[lay.iz] = -1.0 / t;
    vrows.push((erow, 1.0));
    for srow in sensors {
        let mut r = vec![0.0; n];
        r[..lay.np].copy_from_slice(srow);
        vrows.push((r, 0.0));
    }
    vrows
}

/// Controller state update: x' = Ac x + Bc v.
fn controller_update(lay: &Layout, ctrl: &Mimo, vrows: &[Row], a: &mut [f64], b: &mut [f64]) {
    let (n, ic, nc) = (lay.n, lay.ic, lay.nc);
    for r in 0..nc {
        for k in 0..nc {
            a[(ic + r) * n + ic + k] += ctrl.a[r * nc + k];
        }
        for (q, (vr, vd)) in vrows.iter().enumerate() {
            let bq = ctrl.b[r * ctrl.nin + q];
            for k in 0..n {
                a[(ic + r) * n + k] += bq * vr[k];
            }
            b[ic + r] += bq * vd;
        }
    }
}

/// Commands u_j = Cc x + Dc v and their history shift (H'[0] = u_k, H'[i] = H[i−1]); returns
/// per command the rows the plant sees over the frame's two sub-intervals: (old, new), old =
/// u_{k−n_d−1}, new = u_{k−n_d} (u_k itself when n_d = 0).
fn commands(
    lay: &Layout,
    ctrl: &Mimo,
    vrows: &[Row],
    a: &mut [f64],
    b: &mut [f64],
) -> (Vec<Vec<f64>>, Vec<Row>) {
    let (n, ic, nc, nh, nd) = (lay.n, lay.ic, lay.nc, lay.nh, lay.nd);
    let mut new_rows = Vec::with_capacity(lay.ni);
    let mut old_rows = Vec::with_capacity(lay.ni);
    for j in 0..lay.ni {
        let ih = lay.hist(j);
        let mut urow = vec![0.0; n];
        for k in 0..nc {
            urow[ic + k] += ctrl.c[j * nc + k];
        }
        let mut ud = 0.0;
        for (q, (vr, vd)) in vrows.iter().enumerate() {
            let dq = ctrl.d[j * ctrl.nin + q];
            for k in 0..n {
                urow[k] += dq * vr[k];
            }
            ud += dq * vd;
        }
        for k in 0..n {
            a[ih * n + k] += urow[k];
        }
        b[ih] += ud;
        for i in 1..nh {
            a[(ih + i) * n + ih + i - 1] = 1.0;
        }
        let (new_row, new_d) = if nd == 0 {
            (urow, ud)
        } else {
            let mut r = vec![0.0; n];
            r[ih + nd - 1] = 1.0;
            (r, 0.0)
        };
        let mut old_row = vec![0.0; n];
        old_row[ih + nd] = 1.0;
        new_rows.push((new_row, new_d));
        old_rows.push(old_row);
    }
    (old_rows, new_rows)
}

/// Plant state x' = Φ x + Γ_old u_old + Γ_new u_new and the correction integrated over the
/// frame z' = Ψ x + Λ_old u_old + Λ_new u_new.
fn plant_update(
    lay: &Layout,
    map: &FrameMap,
    old_rows: &[Vec<f64>],
    new_rows: &[Row],
    a: &mut [f64],
    b: &mut [f64],
) {
    let (n, np, ni, iz) = (lay.n, lay.np, lay.ni, lay.iz);
    for i in 0..np {
        for k in 0..np {
            a[i * n + k] += map.phi[i * np + k];
        }
        for j in 0..ni {
            let gn = map.gam_new(i, j);
            for k in 0..n {
                a[i * n + k] += map.g_old[i * ni + j] * old_rows[j][k] + gn * new_rows[j].0[k];
            }
            b[i] += gn * new_rows[j].1;
        }
    }
    for k in 0..np {
        a[iz * n + k] += map.psi[k];
    }
    for j in 0..ni {
        let ln = map.lam_new(j);
        for k in 0..n {
            a[iz * n + k] += map.l_old[j] * old_rows[j][k] + ln * new_rows[j].0[k];
        }
        b[iz] += ln * new_rows[j].1;
    }
}
