/* BrakeController: the controller's own state, plain values only (serialized as bytes). */
#ifndef MODEL_H
#define MODEL_H

#define NXA 5          /* augmented states: p_c, p_o, w1, w2, dw2/dt (MPa, MPa, V, MPa, MPa/s) */
#define NY 2           /* measurements: p_c, p_o (MPa) */
#define NSOS 4         /* second-order sections of the w1 filter (order <= 8) */
#define MAX_DELAY 1024 /* ticks of valve-input history for delay_estimator_input and mode 2 */
#define SCHED_N 51     /* points of the mode-2 speed schedule (controller.cancellation.SCHED_N) */
#define MAX_HARM 3     /* mode 2: cancelled harmonics of the shaft frequency at most (w2_harmonics) */

typedef struct {
    double phi[NXA][NXA]; /* the design in use: parameters, or the design_speed grid */
    double gamma[NXA];
    double lc[NXA][NY];
    double x_hat[NXA];     /* current estimate x_hat[k] */
    double u_prev;         /* input fed to the prediction, V above u_zero */
    double z[NSOS][2];     /* filter states, Direct Form II transposed */
    double u_hist[MAX_DELAY];
    /* mode 2: mode 1's estimator and w1 filter beside the scheduled one (the design_speed model, mode 1's
     * input): once the guard has faded the cancellation out, the feedback is mode 1's own */
    double m1_x_hat[NXA];
    double m1_u_prev;
    double m1_z[NSOS][2];
    double m1_hist[MAX_DELAY];
    double c_re, c_im;     /* mode 2: adapted correction c of the cancelling signal */
    double wf[2];          /* mode 2: tracking filter of the oscillator state (MPa, MPa/s) */
    double guard;          /* mode 2: guard gain of the cancellation, 0..1 */
    double sat_f;          /* mode 2: low-passed saturation flag */
    double p_f[3];         /* mode 2: low-passed residual phasor times |q|^2 (re, im) and |q|^2 */
    double trip_omega, trip_ref; /* mode 2: operating point where the guard tripped */
    double mon_t;          /* mode 2: time (s) the guard's monitors have run since they restarted */
    double hold_op[2];     /* mode 2: the operating point (omega, r) low-passed at track_sigma */
    double hold_t;         /* mode 2: time (s) since it changed; c and U_h adapt from ADAPT_HOLD / track_sigma on */
    double hold_r;         /* mode 2: ... since the reference changed, or the w2 frequency not from a settled point: the AFC on the
                            * integrated w2 frequency (w2_afc = 2) adapts from ADAPT_HOLD / track_sigma on */
    /* mode 2, the online identification of the loop's response (adapt_id_dwell > 0), per harmonic k
     * (0: c, the others U_h): the residual phasor E is affine in x, E = E0 + kappa x; windows of
     * whole w2 periods at a constant x give points, a secant gives kappa, x steps to -E0 / kappa */
    double id_sum[MAX_HARM][2];   /* residual phasor summed over the window's measuring part */
    long id_n;                    /* ticks into the window (settling, then measuring) */
    long id_len;                  /* measuring ticks of this window: whole w2 periods */
    long id_sat;                  /* saturated ticks in its measuring part */
    double id_sq;                 /* (p_c - r)^2 summed over it (MPa^2) */
    double id_p0[MAX_HARM];       /* U_h's guard: the window's mean (p_c - r)^2 with U_h = 0 (MPa^2) */
    double id_hx[2];              /* the AFC's U_1 where the harmonics' trial began (their p0 measured) */
    double id_op[2];              /* the operating point (omega, r) the points belong to */
    double id_kap[MAX_HARM][2];   /* kappa: identified, or the design's */
    int id_kknown[MAX_HARM];      /* kappa identified (a secant of two points) */
    double id_e0[MAX_HARM][2];    /* E0, the residual phasor with nothing cancelled (mode 1) */
    int id_e0known[MAX_HARM];     /* 1: measured at x = 0; 2: extrapolated by the secant */
    double id_px[MAX_HARM][2], id_pe[MAX_HARM][2]; /* the last point (x, E) */
    int id_have[MAX_HARM];        /* points at this operating point */
    double id_best[MAX_HARM];     /* the smallest |E| of those points ... */
    double id_bx[MAX_HARM][2], id_be[MAX_HARM][2]; /* ... its x and E */
    int id_blim[MAX_HARM];        /* ... and whether the valve limited it (ID_LIMITED) */
    int id_moved;                 /* the operating point moved since the start (a limited best only then) */
    int id_fails[MAX_HARM];       /* steps in a row that made it worse than mode 1 */
    double id_rho[2];             /* kappa of c over the design's */
    int id_pt;                    /* the hybrid: c takes per-tick steps while the windows' |E| falls */
    double id_plast;              /* ... the last such window's |E| */
    double harm_u[MAX_HARM][2]; /* mode 2: cancelling phasor U_h of harmonic h >= 2 (V); [0]: the AFC's U_1 (w2_afc = 1 or 2, else 0) */
    /* mode 2, the AFC's headroom (w2_afc = 1): the total command u_v_raw's mean and fundamental
     * phasor relative to z, each through two first-order low-passes (V) */
    double afc_m[2], afc_p[2][2];
    int afc_init;          /* the low-passes start from the first mode-2 tick's command */
    double afc_th;         /* w2_afc = 2: the AFC's phase reference, the w2 frequency integrated (rad) */
    int tripped;           /* mode 2: the guard tripped and holds the cancellation off */
    /* mode 2, the guard's level monitor (controller.cancellation, 7): windows of whole w2 periods
     * with the cancellation on; when the residual grows, one with it off (mode 1's level) */
    int lv_state;          /* LV_WATCH, LV_MEASURE (mode 1's level, the cancellation off), LV_ARMED */
    long lv_n, lv_len;     /* ticks into the window (settling, then measuring); its measuring ticks */
    double lv_sum[3];      /* sums over the measuring part: e, j e (j its tick), e^2 (MPa, MPa, MPa^2) */
    double lv_ref;         /* mode 1's level: the mean square of e about its straight line (MPa^2) */
    double lv_last;        /* the last window's, with the cancellation on (MPa^2; 0 before one) */
    double lv_best;        /* the lowest such level at this operating point (MPa^2) */
    int lv_worse;          /* windows in a row above mode 1's level */
    int lv_count;          /* the AFC's windows in a row not LEVEL_STEP below the lowest (while watching) */
    int lv_flat;           /* mode 1's level measured since the AFC's level stopped falling (not grew) */
    int lv_rail;           /* the limits the valve command reached in this window: 1 u_v_min, 2 u_v_max */
    int lv_rails;          /* windows at this operating point in which it reached both */
    double lv_op[2];       /* the operating point (omega, r) the level belongs to */
    int lv_back;           /* the identification stepped back from a failed step the valve limited, since the last level window */
    int lv_since;          /* level windows since the one in which it did (at most LEVEL_BACK) */
    int lv_stepped;        /* a step back came during the present rises */
    int lv_wait;           /* a growth across it waits for the next window (0: none pending) */
    double lv_start;       /* the level before the present rises' first (MPa^2) */
    int trip_why;          /* why the guard tripped: GUARD_WHY_* (0 while it has not) */
    int trip_event;        /* a trip to report in the step's log */
    double mem_x[2];       /* the guard's memory: c - 1 (the AFC's U_1) at its last saturation or bound trip */
    int mem_on, mem_why;   /* ... kept across a reference move (per tick only), and why it tripped */
    double mv_e;           /* the guard's monitor |P| / Q at the last move from a settled point ... */
    int mv_on;             /* ... since there was one */
    double gw_min;         /* the per-tick steps' monitor |P| / Q at its lowest since they ran at this point ... */
    double gw_c[2];        /* ... and c there (the growth trip, GUARD_WHY_GROWTH) */
    int hist_pos;
    int delay_ticks;
    int mode_run;          /* the mode the last tick ran: a tunable mode change hands the estimator over */
    long long ticks;
} ModelState;

#endif
