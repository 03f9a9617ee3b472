/*
 * Scenario reader: the one JSON scenario format (models/scenario.py), read
 * with harness/src/json_reader.c (Python's json grammar and error reports)
 * and validated against the generated schema table
 * (generated/heli_scenario_schema.h), so C and Python accept the same files
 * and give the same message for the same file.
 */
#ifndef HELI_SCENARIO_H
#define HELI_SCENARIO_H

#include <stddef.h>

#include "heli_layout.h"

enum { HELI_BACKEND_SIM = 0, HELI_BACKEND_UDP = 1, HELI_BACKEND_QUANSER = 2 };
enum { HELI_ESTIMATOR_FILTER = 0, HELI_ESTIMATOR_KALMAN = 1 }; /* rig.estimator, in its choices' order */

typedef struct {
  char name[128];
  int param_set;                 /* index of the plant.parameter_set choice (heli_scenario_schema.h) */
  double refp[HELI_NREFP];       /* REFP, SI */
  double pc[HELI_NPC];           /* PC */
  double pp[HELI_NPP];           /* PP: the controller's model of the plant (the law, the estimator) */
  double pp_true[HELI_NPP];      /* PP of the simulated plant: true_plant.* over pp (= pp unless given) */
  double x0[HELI_NX];            /* X(0) = [z(0), est(0)], SI */
  double t_end;                  /* s */
  double dt;                     /* s: RK4 step (continuous) or plant sub-step (sampled) */
  int sampled;                   /* 0 continuous, 1 sampled (ZOH at rig.sample_rate_hz) */
  long decimate;                 /* CSV: every n-th step */
  int integrator;                /* continuous mode: HELI_INTEGRATOR_RK4 (0) or _RODAS5P (1), heli_simulate.h */
  double rtol, atol;             /* rodas5p tolerances */
  struct {
    double sample_rate_hz;       /* Hz */
    double run_time_s;           /* s */
    int backend;                 /* HELI_BACKEND_* */
    double theta_limit;          /* rad (|theta| above: safe stop) */
    double psi_limit;            /* rad */
    double rate_limit;           /* rad/s */
    double theta_rest;           /* rad, pitch angle at encoder count 0 */
    double enc_counts_p, enc_counts_y;  /* counts/rev */
    double enc_sign_p, enc_sign_y;      /* +1 / -1 */
    double vel_wc;               /* rad/s */
    double vel_zeta;             /* 1 */
    int udp_port;
    double udp_timeout_s;        /* s */
    int udp_max_lost;
    int max_overrun_streak;
    int lock_memory;             /* bool */
    int realtime;                /* bool */
    int estimator;               /* HELI_ESTIMATOR_* (rig.estimator) */
    int delay_samples;           /* SAFETY: 0 or 1 (rig.delay_samples): the volts of t_k written at t_k or t_{k+1} */
  } rig;
  struct {                       /* estimator.* (models/estimator.py), used when rig.estimator = kalman */
    double q_acc;                /* (rad/s^2)^2/Hz */
    double q_dist;               /* (rad/s^3)^2/Hz */
    int substeps;                /* RK4 sub-steps of the prediction per period */
    double innov_limit_counts;   /* SAFETY: innovation bound, counts of each axis */
    int innov_periods;           /* SAFETY: periods in a row beyond it before the safe stop */
    double innov_model_error;    /* SAFETY: relative input-acceleration error the bound tolerates (heli_estimator.h) */
  } est;
} heli_scenario;

/* Read and validate a scenario file. Returns 0 on success; otherwise -1 and a
 * message in err that starts with the offending key's dotted path (or the
 * file name for I/O and JSON syntax errors). Never aborts. */
int heli_scenario_load(const char *path, heli_scenario *out, char *err, size_t errlen);

/* Same, from a NUL-terminated JSON text (used by the fuzzer and tests); a relative plant.parameter_file is
 * opened from the working directory (heli_scenario_load: from the scenario file's directory). */
int heli_scenario_parse(const char *json, heli_scenario *out, char *err, size_t errlen);

#endif /* HELI_SCENARIO_H */
