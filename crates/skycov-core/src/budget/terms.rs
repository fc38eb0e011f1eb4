//! The budget of one asterism: variance terms per axis (mas²), their total and the jitter
//! (docs/conventions.md: jitter = √((σx² + σy²)/2), the seed's "1-axis rms").

/// Budget terms in mas² per axis [x, y].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Budget {
    pub valid: bool,
    /// Index of the chosen frame rate (meaningless when invalid).
    pub rate: usize,
    /// Controller-table nodes chosen per axis.
    pub nodes: [usize; 2],
    /// Loop horizon per axis (s) at which the tomography was assessed (0 without horizons).
    pub horizon_s: [f64; 2],
    pub n_used: usize,
    pub tomography: [f64; 2],
    pub noise: [f64; 2],
    /// The controller residuals on the disturbance components: the turbulence (`temporal`;
    /// with loop horizons, booked at the node's horizon), wind shake and vibrations.
    pub temporal: [f64; 2],
    pub windshake: [f64; 2],
    pub vibration: [f64; 2],
    /// The unmodelled telescope jitter (TIPTOP's `jitter_FWHM`): added after the loop and/or
    /// its residual through the chosen controller ([`super::system::TelescopeJitter`]).
    pub telescope_jitter: [f64; 2],
}

impl Budget {
    /// Total variance per axis [σ²_x, σ²_y] (mas²): the sum of the terms.
    pub fn total(&self) -> [f64; 2] {
        let mut t = [0.0; 2];
        for a in 0..2 {
            // the jitter last: with none (0.0) the sum is the one without it, bit for bit
            t[a] = self.tomography[a]
                + self.noise[a]
                + self.temporal[a]
                + self.windshake[a]
                + self.vibration[a]
                + self.telescope_jitter[a];
        }
        t
    }

    /// σ²_x + σ²_y (mas²): what the frame-rate choice and the asterism search minimise.
    #[inline]
    pub fn total_xy(&self) -> f64 {
        let t = self.total();
        t[0] + t[1]
    }

    /// Jitter √((σ²_x + σ²_y)/2) (mas rms, one axis; docs/conventions.md).
    pub fn jitter_mas(&self) -> f64 {
        (0.5 * self.total_xy()).sqrt()
    }
}
