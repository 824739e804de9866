/* HydraulicBrake: the model's own state, plain values only (serialized as bytes). */
#ifndef MODEL_H
#define MODEL_H

/* Valve-input history for the dead time: enough entries for a command change every
 * 20 us across the longest allowed dead time; older entries are dropped with a warning. */
#define HISTORY_LEN 1024

typedef struct {
    double t;   /* when the command was set, s */
    double u;   /* the command after clipping and the dead zone, V above u_zero */
    double eff; /* when it takes effect at the valve: t + dead time, s */
    int falling; /* below the command before it */
} HistoryEntry;

typedef struct {
    HistoryEntry h[HISTORY_LEN]; /* ring buffer, oldest at 'first' */
    int first;
    int count;
    int overflow_warned;
} ModelState;

#endif
