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
    double c_re, c_im;     /* mode 2: adapted correction c of the cancelling signal */
    double wf[2];          /* mode 2: tracking filter of the oscillator state (MPa, MPa/s) */
    double guard;          /* mode 2: guard gain of the cancellation, 0..1 */
    double sat_f;          /* mode 2: low-passed saturation flag */
    double p_f[3];         /* mode 2: low-passed residual phasor times |q|^2 (re, im) and |q|^2 */
    double trip_omega, trip_ref; /* mode 2: operating point where the guard tripped */
    double mon_t;          /* mode 2: time (s) the guard's monitors have run since they restarted */
    double hold_op[2];     /* mode 2: the operating point (omega, r) low-passed at track_sigma */
    double hold_t;         /* mode 2: time (s) since it changed; c and U_h adapt from ADAPT_HOLD / track_sigma on */
    double id_sum[MAX_HARM][2];   /* mode 2, phase search per harmonic: residual phasor summed over the window */
    double id_prev[MAX_HARM];     /* |mean residual| of the last window (-1: none yet) */
    double id_best[MAX_HARM];     /* the lowest since the candidate was taken */
    double id_start[MAX_HARM][2]; /* c (or U_h) at the window's start */
    long id_n[MAX_HARM];          /* ticks in the window */
    double id_op[2];              /* the operating point (omega, r) the search judges at */
    int id_cand[MAX_HARM];        /* candidate phase of rho: 0, 180, 90, 270 degrees */
    int id_ok[MAX_HARM];          /* the candidate has reduced the residual */
    int id_tried[MAX_HARM];       /* candidates rejected since the operating point was new (to 3) */
    double harm_u[MAX_HARM][2]; /* mode 2: cancelling phasor U_h of harmonic h >= 2 (V; [0] unused) */
    int tripped;           /* mode 2: the guard tripped and holds the cancellation off */
    int hist_pos;
    int delay_ticks;
    long long ticks;
} ModelState;

#endif
