/*
 * marsnav_dart: one SDF world in Gazebo Fortress's physics layer (ign-physics5 + dartsim),
 * with Gazebo's DiffDrive and PosePublisher emulated, behind a C ABI for ctypes.
 *
 * Every function that can fail returns a status (or NULL); the one-line message of the last
 * failure in the calling thread is marsnav_dart_last_error(). Nothing throws across the ABI,
 * and nothing aborts: ODE's internal errors (whose default handlers call abort()) and diverging
 * states become MARSNAV_DART_EPHYSICS; a world whose step failed refuses to step again.
 */
#ifndef MARSNAV_DART_H
#define MARSNAV_DART_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

#if defined(__GNUC__)
#define MARSNAV_DART_API __attribute__((visibility("default")))
#else
#define MARSNAV_DART_API
#endif

/* Bumped whenever a signature or struct below changes; the Python wrapper checks it. */
#define MARSNAV_DART_ABI_VERSION 3

enum marsnav_dart_status {
  MARSNAV_DART_OK = 0,
  MARSNAV_DART_EINVAL = 1,   /* a bad argument: non-finite command, bad duration, NULL */
  MARSNAV_DART_EWORLD = 2,   /* the world file, or a model/link/joint it should contain */
  MARSNAV_DART_EENGINE = 3,  /* the dartsim plugin: missing, unloadable, lacking a feature */
  MARSNAV_DART_EPHYSICS = 4, /* the simulation itself failed (an engine error, a failed world) */
  MARSNAV_DART_EDIVERGED = 5 /* the state diverged: non-finite, or a rover link beyond 10 km */
};

typedef struct marsnav_dart marsnav_dart; /* opaque */

/* One gz::math::SpeedLimiter's bounds; -INFINITY / +INFINITY mean "no limit". */
typedef struct {
  double min_velocity, max_velocity;
  double min_acceleration, max_acceleration;
  double min_jerk, max_jerk;
} marsnav_dart_limits;

/* The DiffDrive plugin's numbers (metres, seconds, radians). */
typedef struct {
  double wheel_separation_m;
  double wheel_radius_m;
  marsnav_dart_limits linear;  /* m/s, m/s^2, m/s^3 */
  marsnav_dart_limits angular; /* rad/s, rad/s^2, rad/s^3 */
} marsnav_dart_drive;

/* The start of one touch between a rover link and an obstacle: any collision shape of any other
 * model but a <plane> (the ground), whatever the model's name. */
typedef struct {
  double time_s;
  const char *boulder; /* obstacle model name; owned by the handle, valid until destroy */
  const char *link;    /* rover link name; owned by the handle */
  double position[3];  /* contact point, world frame (m) */
  double depth_m;      /* penetration depth (m, >= 0) */
} marsnav_dart_contact;

MARSNAV_DART_API int marsnav_dart_abi_version(void);
MARSNAV_DART_API const char *marsnav_dart_last_error(void);
MARSNAV_DART_API int marsnav_dart_last_status(void);
/* The plugin file used when neither the argument nor MARSNAV_DART_PLUGIN names one. */
MARSNAV_DART_API const char *marsnav_dart_default_plugin(void);

/* Load world_path with sdformat12 and build it in dartsim, configured as Gazebo Fortress
 * configures it: the world's <physics><dart><collision_detector> and <dart><solver><solver_type>
 * if it has them, else dartsim's defaults (ODE, Dantzig); the step is <max_step_size>.
 * rover_model is the model whose model-frame pose is reported and whose collisions count for
 * obstacle contacts. A <max_step_size> outside [1e-4, 0.01] s is EWORLD. plugin_path NULL or "" means: $MARSNAV_DART_PLUGIN, else
 * marsnav_dart_default_plugin(). NULL on error. */
MARSNAV_DART_API marsnav_dart *marsnav_dart_create(const char *world_path, const char *rover_model,
                                                   const char *plugin_path);
/* The same from SDF text held in memory; source_name names it in error messages. */
MARSNAV_DART_API marsnav_dart *marsnav_dart_create_text(const char *sdf_text,
                                                        const char *source_name,
                                                        const char *rover_model,
                                                        const char *plugin_path);
/* Frees the world; one whose step failed part-way (advance returned EPHYSICS from inside the
 * engine) is left allocated, since freeing a world left inconsistent could crash. */
MARSNAV_DART_API void marsnav_dart_destroy(marsnav_dart *sim);

/* Attach DiffDrive to the rover's wheel joints; until then the wheels are passive. */
MARSNAV_DART_API int marsnav_dart_set_drive(marsnav_dart *sim, const char *const *left_joints,
                                            size_t n_left, const char *const *right_joints,
                                            size_t n_right, const marsnav_dart_drive *drive);
/* A cmd_vel Twist (linear.x, angular.z), held until the next; non-finite is EINVAL. */
MARSNAV_DART_API int marsnav_dart_command(marsnav_dart *sim, double linear_m_s, double angular_rad_s);
/* Run `seconds` of sim time: a non-negative whole number of physics steps, at most 1000000
 * (more, or non-finite, negative or not whole, is EINVAL and steps nothing). EDIVERGED when a
 * step diverges (non-finite rover state, or a link beyond 10 km), EPHYSICS when ODE reports an
 * internal error; the world then refuses every further step (EPHYSICS). EINVAL, stepping
 * nothing, when the states being recorded would exceed 256 MiB. */
MARSNAV_DART_API int marsnav_dart_advance(marsnav_dart *sim, double seconds);
/* The same for a count of steps (0 .. 1000000): a caller stepping in short chunks lets its own
 * signal handlers run between them. */
MARSNAV_DART_API int marsnav_dart_advance_steps(marsnav_dart *sim, long long steps);

/* Model-frame pose (x m, y m, yaw rad), as PosePublisher reports it. */
MARSNAV_DART_API int marsnav_dart_pose(const marsnav_dart *sim, double out_x_y_yaw[3]);
/* The twist the wheels execute after the limiters (m/s, rad/s). */
MARSNAV_DART_API int marsnav_dart_limited(const marsnav_dart *sim, double out_linear_angular[2]);
MARSNAV_DART_API double marsnav_dart_time(const marsnav_dart *sim);      /* sim time, s */
MARSNAV_DART_API double marsnav_dart_step_size(const marsnav_dart *sim); /* physics step, s */

MARSNAV_DART_API size_t marsnav_dart_contact_count(const marsnav_dart *sim);
MARSNAV_DART_API int marsnav_dart_get_contact(const marsnav_dart *sim, size_t index,
                                          marsnav_dart_contact *out);
/* Total sim time during which any rover collision touched any obstacle (s). */
MARSNAV_DART_API double marsnav_dart_contact_time(const marsnav_dart *sim);

/* Every contact point DART found in the last step, all pairs (wheels on the ground included). */
MARSNAV_DART_API size_t marsnav_dart_step_contacts(const marsnav_dart *sim);
/* The collision detector and LCP solver in use, as dartsim names them ("ode",
 * "DantzigBoxedLcpSolver"); owned by the handle. */
MARSNAV_DART_API const char *marsnav_dart_collision_detector(const marsnav_dart *sim);
MARSNAV_DART_API const char *marsnav_dart_solver(const marsnav_dart *sim);

/* The reference point at 10 Hz (the first at t = 0): copies points [start, start + max) into
 * xy (x0, y0, x1, y1, ...) and returns how many it copied. */
MARSNAV_DART_API size_t marsnav_dart_trail_count(const marsnav_dart *sim);
MARSNAV_DART_API size_t marsnav_dart_trail(const marsnav_dart *sim, size_t start, double *xy,
                                           size_t max_points);

/* The rover's links, in the engine's order; a name is owned by the handle (NULL: bad index). */
MARSNAV_DART_API size_t marsnav_dart_link_count(const marsnav_dart *sim);
MARSNAV_DART_API const char *marsnav_dart_link_name(const marsnav_dart *sim, size_t index);
/* World pose of every rover link: 7 doubles each (x, y, z m; qw, qx, qy, qz), link_count() of them. */
MARSNAV_DART_API int marsnav_dart_link_poses(const marsnav_dart *sim, double *out);

/* From now on (and now), keep a state every period_s of sim time (a positive multiple of the
 * step, else EINVAL): time (s), trail length (points), then the link poses as link_poses() gives
 * them, 2 + 7 * link_count() doubles per state. */
MARSNAV_DART_API int marsnav_dart_record_states(marsnav_dart *sim, double period_s);
MARSNAV_DART_API size_t marsnav_dart_state_count(const marsnav_dart *sim);
/* Copies states [start, start + max_states) into out and returns how many it copied. */
MARSNAV_DART_API size_t marsnav_dart_states(const marsnav_dart *sim, size_t start, double *out,
                                            size_t max_states);

#ifdef __cplusplus
}
#endif

#endif /* MARSNAV_DART_H */
