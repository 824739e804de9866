/* The master's step loop in C, for slots that are all FMUs: the same algorithm as
 * master.py's Python loop (Gauss-Seidel or Jacobi, links from slot outputs and external
 * signals, one recorded row per communication point), without the interpreter per step.
 * Any number of slots. C99, no allocation, no I/O. */
#include <stddef.h>
#include <string.h>

typedef int (*SetReal)(void *, const unsigned *, size_t, const double *);
typedef int (*GetReal)(void *, const unsigned *, size_t, double *);
typedef int (*DoStep)(void *, double, double, int);
/* Called with the number of steps done (k + 1) every `every` steps; non-zero stops the loop. */
typedef int (*Progress)(long steps_done);

typedef struct {
    void *component;
    SetReal set_real;
    GetReal get_real;
    DoStep do_step;
    size_t n_in;
    const unsigned *in_vr;
    double *in_buf;
    size_t n_out;
    const unsigned *out_vr;
    double *out_buf;
    double *prev_buf; /* Jacobi: the outputs of the previous communication point */
} LoopSlot;

/* kind 0: dst input <- src slot output; kind 1: dst input <- external signal src_index */
typedef struct {
    int kind;
    int src_slot;
    int src_index;
    int dst_slot;
    int dst_index;
} Link;

enum { SB_CALL_SET = 0, SB_CALL_STEP = 1, SB_CALL_GET = 2, SB_CALL_PROGRESS = 3 };

static int failed(int status, int slot, int call, long k, int *failed_slot, int *failed_call, long *failed_k) {
    *failed_slot = slot;
    *failed_call = call;
    *failed_k = k;
    return status;
}

/* Run steps k_begin .. k_end - 1 and write their rows (the values at t_{k+1}) to
 * rows[0 .. k_end - k_begin - 1]. `links` are sorted by dst_slot. `progress` (or NULL)
 * is called after the row of step k when (k + 1) % every == 0.
 * Returns 0; or the failing FMI status (> 1) with *failed_slot, *failed_call
 * (SB_CALL_SET, _STEP, _GET) and *failed_k set; or -1 when progress asked to stop
 * (*failed_call = SB_CALL_PROGRESS, *failed_k = the last step done). */
int sb_run(LoopSlot *slots, int n_slots, const Link *links, int n_links, int jacobi,
           const double *signals, int n_signals, long n_points, long long start_ns, long long step_ns,
           long k_begin, long k_end, double *rows, int n_cols, Progress progress, long every,
           int *failed_slot, int *failed_call, long *failed_k) {
    long k;
    int i, l, status;
    double h = (double)step_ns * 1e-9;
    for (k = k_begin; k < k_end; k++) {
        double t = (double)(start_ns + (long long)k * step_ns) * 1e-9;
        double *row = rows + (size_t)(k - k_begin) * (size_t)n_cols;
        int col = 0;
        if (jacobi)
            for (i = 0; i < n_slots; i++) memcpy(slots[i].prev_buf, slots[i].out_buf, slots[i].n_out * sizeof(double));
        for (i = 0, l = 0; i < n_slots; i++) {
            LoopSlot *s = &slots[i];
            for (; l < n_links && links[l].dst_slot == i; l++) {
                const Link *ln = &links[l];
                if (ln->kind == 0)
                    s->in_buf[ln->dst_index] = (jacobi ? slots[ln->src_slot].prev_buf : slots[ln->src_slot].out_buf)[ln->src_index];
                else
                    s->in_buf[ln->dst_index] = signals[(size_t)ln->src_index * (size_t)n_points + (size_t)k];
            }
            status = s->n_in ? s->set_real(s->component, s->in_vr, s->n_in, s->in_buf) : 0;
            if (status > 1) return failed(status, i, SB_CALL_SET, k, failed_slot, failed_call, failed_k);
            status = s->do_step(s->component, t, h, 1);
            if (status > 1) return failed(status, i, SB_CALL_STEP, k, failed_slot, failed_call, failed_k);
            if (!jacobi) {
                status = s->get_real(s->component, s->out_vr, s->n_out, s->out_buf);
                if (status > 1) return failed(status, i, SB_CALL_GET, k, failed_slot, failed_call, failed_k);
            }
        }
        if (jacobi)
            for (i = 0; i < n_slots; i++) {
                LoopSlot *s = &slots[i];
                status = s->get_real(s->component, s->out_vr, s->n_out, s->out_buf);
                if (status > 1) return failed(status, i, SB_CALL_GET, k, failed_slot, failed_call, failed_k);
            }
        row[col++] = (double)(start_ns + (long long)(k + 1) * step_ns) * 1e-9;
        for (i = 0; i < n_signals; i++) row[col++] = signals[(size_t)i * (size_t)n_points + (size_t)(k + 1)];
        for (i = 0; i < n_slots; i++) {
            memcpy(row + col, slots[i].out_buf, slots[i].n_out * sizeof(double));
            col += (int)slots[i].n_out;
        }
        if (progress != NULL && every > 0 && (k + 1) % every == 0 && progress(k + 1))
            return failed(-1, -1, SB_CALL_PROGRESS, k, failed_slot, failed_call, failed_k);
    }
    return 0;
}
