/*
 * The master's compiled macro-step loop in C (orchestrator/steploop.py builds and loads it).
 *
 * orchestrator.master.Simulation compiles each macro step into a flat list of FMI 2.0 calls bound to
 * preallocated arrays; with no observer to call between steps, this runs those lists for a range of
 * macro steps without going back to Python: the same calls, in the same order, with the same
 * arguments, so every value is the same, bit for bit, as the Python loop's.
 *
 * Ops (struct rdv_op, mirrored by ctypes in steploop.py):
 *   RDV_RW      fn(comp, vr, n, values)              fmi2GetReal/Integer/Boolean, fmi2SetXXX
 *   RDV_STEP    fn(comp, t_k, h, fmi2True)           fmi2DoStep at the macro step's time t_k = t0 + k H;
 *                                                    *seq is incremented first (it tags the FMU's log lines)
 *   RDV_AFFINE  out[i] = in[i] * factor[i] + offset[i]   an SSP linear transformation of a Real connection
 *
 * Compiled with -ffp-contract=off: t0 + k H and the affine map are rounded as Python rounds them.
 */
#include <stddef.h>

typedef int (*rdv_rw_fn)(void *, const unsigned int *, size_t, void *);
typedef int (*rdv_step_fn)(void *, double, double, int);

enum { RDV_RW = 0, RDV_STEP = 1, RDV_AFFINE = 2 };

typedef struct {
    int kind;
    void *fn;
    void *comp;
    const unsigned int *vr;
    size_t n;
    void *values;
    double h;
    long *seq;
    const double *factor;
    const double *offset;
    double *out;
} rdv_op;

/*
 * Run macro steps k = k0 .. k1 - 1. cycles[r] (counts[r] ops) takes the values at t_k to t_k+1 for
 * k % period == r. *time is set to t_k before each step's calls. Returns 0 when every call returned
 * fmi2OK or fmi2Warning; else the first status above fmi2Warning, with the macro step in *k_at and the
 * op's index in its cycle in *op_at (on success *k_at is k1).
 */
int rdv_run(const rdv_op *const *cycles, const long *counts, long period, long k0, long k1, double t0, double H,
            double *time, long *k_at, long *op_at)
{
    for (long k = k0; k < k1; ++k) {
        const double t = t0 + (double)k * H;
        const long r = k % period;
        const rdv_op *ops = cycles[r];
        const long m = counts[r];
        *time = t;
        for (long j = 0; j < m; ++j) {
            const rdv_op *o = &ops[j];
            int st = 0;
            if (o->kind == RDV_RW) {
                st = ((rdv_rw_fn)o->fn)(o->comp, o->vr, o->n, o->values);
            } else if (o->kind == RDV_STEP) {
                ++*o->seq;
                st = ((rdv_step_fn)o->fn)(o->comp, t, o->h, 1);
            } else {
                const double *in = (const double *)o->values;
                for (size_t i = 0; i < o->n; ++i) o->out[i] = in[i] * o->factor[i] + o->offset[i];
            }
            if (st > 1) {
                *k_at = k;
                *op_at = j;
                return st;
            }
        }
    }
    *k_at = k1;
    return 0;
}
