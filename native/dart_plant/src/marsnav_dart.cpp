// marsnav_dart: an SDF world run by ign-physics5's dartsim plugin, stepped the way Gazebo
// Fortress steps it for this project's rover (gz-sim ign-gazebo6: systems/physics/Physics.cc,
// systems/diff_drive/DiffDrive.cc, systems/pose_publisher), behind the C ABI of marsnav_dart.h.
//
// The world is configured as Gazebo Fortress configures it (README.md, "What Gazebo Fortress
// configures"): dartsim's defaults (ODE collision detector, Dantzig boxed-LCP solver, up to 10000
// contacts, planes as 2100 m boxes), overridden only by the world's own
// <physics><dart><collision_detector> and <dart><solver><solver_type>, which gz-sim passes to
// the CollisionDetector and Solver features; the step is the world's <max_step_size>.
//
// One physics step, in Gazebo's system order:
//   PreUpdate   DiffDrive writes the wheel speeds it computed last PostUpdate as joint
//               velocity commands (SetJointVelocityCommandFeature: a DART servo per wheel);
//   Update      Physics steps the world by <max_step_size> (ForwardStep);
//   PostUpdate  DiffDrive passes the held cmd_vel through gz::math::SpeedLimiter (linear and
//               angular) into new wheel speeds; rover-obstacle contacts of the step are read
//               from DART's collision result of the step (the list GetContactsFromLastStepFeature
//               converts); the 10 Hz trail point and, when recording, the rover's link poses.
//
// An obstacle is every collision shape of every model but the rover's, except the ground
// planes, whatever the model is called: a world the Python check refuses, run anyway, reports
// every touch. Every step loop has a budget (kMaxStepsPerCall, kMaxStateBytes) and the step is
// bounded at load (kMinStepS, kMaxStepS), so no call runs unbounded or silently does nothing.

#include "marsnav_dart.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <memory>
#include <mutex>
#include <sstream>
#include <stdexcept>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <vector>

#include <cstdarg>
#include <cstdio>

#include <cxxabi.h>
#include <dlfcn.h>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

#include <dart/collision/CollisionObject.hpp>
#include <dart/collision/CollisionResult.hpp>
#include <dart/constraint/ConstraintSolver.hpp>
#include <dart/dynamics/BodyNode.hpp>
#include <dart/dynamics/ShapeFrame.hpp>
#include <dart/dynamics/ShapeNode.hpp>
#include <dart/dynamics/Skeleton.hpp>
#include <dart/simulation/World.hpp>

#include <ode/error.h>

#include <ignition/math/Pose3.hh>
#include <ignition/math/SpeedLimiter.hh>
#include <ignition/math/eigen3/Conversions.hh>
#include <ignition/physics/FindFeatures.hh>
#include <ignition/physics/ForwardStep.hh>
#include <ignition/physics/FrameSemantics.hh>
#include <ignition/physics/GetEntities.hh>
#include <ignition/physics/Joint.hh>
#include <ignition/physics/RequestEngine.hh>
#include <ignition/physics/World.hh>
#include <ignition/physics/config.hh>
#include <ignition/physics/dartsim/World.hh>
#include <ignition/physics/sdf/ConstructWorld.hh>
#include <ignition/plugin/Loader.hh>
#include <ignition/plugin/PluginPtr.hh>

#include <sdf/Collision.hh>
#include <sdf/Console.hh>
#include <sdf/Element.hh>
#include <sdf/Geometry.hh>
#include <sdf/Joint.hh>
#include <sdf/Link.hh>
#include <sdf/Model.hh>
#include <sdf/Physics.hh>
#include <sdf/Root.hh>
#include <sdf/World.hh>

namespace {

namespace gp = ignition::physics;

// Exactly what this file uses; RequestEngine names the ones a plugin lacks. CollisionDetector
// and Solver are the features gz-sim's Physics system sets from the world's <dart> element;
// RetrieveWorld (the dartsim plugin's own) gives the DART world whose collision result of each
// step the contacts are read from.
using Features = gp::FeatureList<
    gp::sdf::ConstructSdfWorld,
    gp::GetModelFromWorld,
    gp::GetLinkFromModel,
    gp::GetJointFromModel,
    gp::GetBasicJointProperties,
    gp::LinkFrameSemantics,
    gp::SetJointVelocityCommandFeature,
    gp::ForwardStep,
    gp::CollisionDetector,
    gp::Solver,
    gp::dartsim::RetrieveWorld>;
using Policy = gp::FeaturePolicy3d;
using EnginePtr = gp::EnginePtr<Policy, Features>;
using WorldPtr = gp::WorldPtr<Policy, Features>;
using ModelPtr = gp::ModelPtr<Policy, Features>;
using LinkPtr = gp::LinkPtr<Policy, Features>;
using JointPtr = gp::JointPtr<Policy, Features>;
using ShapeNodeKey = const dart::dynamics::ShapeNode *;

constexpr double kTrailPeriodS = 0.1;  // the video's trail, as Simulation.TRAIL_PERIOD_S
constexpr double kContactGapS = 0.5;   // as Simulation.CONTACT_GAP_S: a pushing rover makes and
                                       // breaks contact points every few steps
// The world's step bounds, as marsnav/sdf/physics.py (MIN_STEP_S, MAX_STEP_S) says why: below
// 0.1 ms a run takes hours (a step costs the same whatever its length; 1e-9 s never ends), above
// 10 ms the step skips DiffDrive's ramps.
constexpr double kMinStepS = 1e-4;
constexpr double kMaxStepS = 0.01;
// Most steps one advance may run, as marsnav/sim/timestep.py (MAX_STEPS_PER_CALL).
constexpr int64_t kMaxStepsPerCall = 1000000;
// Most memory the recorded states may take (a state is 2 + 7 * links doubles): an episode's
// video at one state per 4 ms step takes under 40 MB.
constexpr std::size_t kMaxStateBytes = std::size_t{256} << 20;
// Smallest mass (kg) and principal moment (kg m^2) of a moving link, as marsnav/sdf/physics.py
// (MIN_LINK_MASS_KG, MIN_LINK_INERTIA_KG_M2) says why: a 1e-9 kg link makes the LCP matrix so
// ill-conditioned that an assertion of Debian's DART (BoxedLcpConstraintSolver, isSymmetric)
// aborts the process, which no handler of ours can catch.
constexpr double kMinLinkMassKg = 1e-3;
constexpr double kMinLinkInertiaKgM2 = 1e-6;
constexpr std::size_t kPoseDoubles = 7;  // x, y, z, qw, qx, qy, qz of one link
constexpr const char *kPluginEnv = "MARSNAV_DART_PLUGIN";
// A rover this far from the world origin has left any world (the ground box is 2100 m wide):
// the step is refused before ODE's collision pass sees it, because ODE aborts the process on a
// huge bounding box (its hash space's "aabbBound" assertion) rather than reporting an error.
constexpr double kMaxDistanceM = 1.0e4;

// A failure with its status; caught at the ABI boundary and turned into the thread's error.
struct Failure : std::runtime_error {
  int status;
  Failure(int s, const std::string &message) : std::runtime_error(message), status(s) {}
};

thread_local std::string g_error;
thread_local int g_status = MARSNAV_DART_OK;

int record(int status, const std::string &message) {
  g_status = status;
  g_error = message;
  return status;
}

// Runs body, converting every exception into a status so that nothing unwinds into C/Python.
template <typename Body>
int guarded(Body &&body) {
  try {
    body();
    return MARSNAV_DART_OK;  // the last failure's message stays readable
  } catch (const Failure &failure) {
    return record(failure.status, failure.what());
  } catch (const std::exception &error) {
    return record(MARSNAV_DART_EPHYSICS, std::string("internal error: ") + error.what());
  } catch (...) {
    return record(MARSNAV_DART_EPHYSICS, "internal error: unknown exception");
  }
}

// ODE reports an internal error (a failed dIASSERT, e.g. a non-finite or huge bounding box) by
// calling its error or debug handler, whose default calls abort(): one bad step would kill the
// whole Python process. These handlers throw instead; the exception unwinds through ODE and DART
// (both C++, built with unwind tables) to guarded(), which turns it into EPHYSICS, and the
// world is marked failed (it may be inconsistent mid-step). The handlers are process-wide; this
// library is the only ODE user in a marsnav process.
[[noreturn]] void odeFailure(const char *kind, int number, const char *format, va_list args) {
  char text[512];
  std::vsnprintf(text, sizeof text, format ? format : "", args);
  throw Failure(MARSNAV_DART_EPHYSICS, std::string("ODE (DART's collision detector) ") + kind + " " +
                                           std::to_string(number) + ": " + text);
}
void odeError(int number, const char *format, va_list args) { odeFailure("error", number, format, args); }
void odeDebug(int number, const char *format, va_list args) {
  odeFailure("internal error", number, format, args);
}
void installOdeHandlers() {
  static std::once_flag once;
  std::call_once(once, [] {
    dSetErrorHandler(odeError);
    dSetDebugHandler(odeDebug);
  });
}

// The ABI promises one line of reasonable length; sdformat can quote a whole world in one error.
std::string oneLine(std::string text, std::size_t limit = 300) {
  std::replace(text.begin(), text.end(), '\n', ' ');
  while (!text.empty() && text.back() == ' ') text.pop_back();
  if (text.size() > limit) text = text.substr(0, limit) + "...";
  return text;
}

// sdformat prints the detail of an XML error (tinyxml2's code and line) on its console, not in
// the Errors it returns; capture its console while it loads, to put the detail in the message.
class SdfConsoleCapture {
 public:
  SdfConsoleCapture() : lock_(mutex()), stream_(sdf::Console::Instance()->GetMsgStream()) {
    previous_ = stream_.GetStream();
    stream_.SetStream(&buffer_);
  }
  ~SdfConsoleCapture() { stream_.SetStream(previous_); }

  // Warnings of a load that succeeded go where sdformat would have printed them.
  void replay() {
    if (previous_ && !buffer_.str().empty()) *previous_ << buffer_.str() << std::flush;
  }

  // The first message, without the colour codes and the "Error [parser.cc:719]" prefix.
  std::string firstMessage() const {
    std::string text = buffer_.str(), plain;
    for (std::size_t i = 0; i < text.size(); ++i) {
      if (text[i] == '\033') {
        while (i < text.size() && text[i] != 'm') ++i;
      } else {
        plain += text[i];
      }
    }
    plain = plain.substr(0, plain.find('\n'));
    const std::size_t bracket = plain.find("] ");
    if (bracket != std::string::npos && plain.find('[') < bracket) plain = plain.substr(bracket + 2);
    return oneLine(plain);
  }

 private:
  static std::mutex &mutex() {
    static std::mutex m;  // the console is process-wide
    return m;
  }
  std::lock_guard<std::mutex> lock_;
  sdf::Console::ConsoleStream &stream_;
  std::ostream *previous_ = nullptr;
  std::ostringstream buffer_;
};

std::string describe(const std::string &path, const sdf::Errors &errors,
                     const std::string &detail = "") {
  std::ostringstream out;
  const sdf::Error &first = errors.front();
  std::string message = first.Message();
  // "Unable to read SDF string: <the whole text>" says nothing the caller does not know.
  if (message.rfind("Unable to read", 0) == 0) message = message.substr(0, message.find(':'));
  out << path;
  if (first.LineNumber()) out << ":" << *first.LineNumber();
  out << ": sdformat" << SDF_MAJOR_VERSION << ": " << oneLine(message);
  if (!detail.empty()) out << " (" << detail << ")";
  if (errors.size() > 1) out << " (and " << errors.size() - 1 << " more)";
  return out.str();
}

std::string demangled(const std::string &name) {
  int status = 0;
  char *plain = abi::__cxa_demangle(name.c_str(), nullptr, nullptr, &status);
  std::string out = status == 0 && plain ? plain : name;
  std::free(plain);
  return out;
}

std::string defaultPlugin() {
  // The file Gazebo Fortress's Physics system loads when the world names no <engine>, from
  // the directory ign-physics was built to install engines in (its config.hh).
  return std::string(IGNITION_PHYSICS_ENGINE_INSTALL_DIR) + "/libignition-physics-dartsim-plugin.so";
}

std::string pluginPath(const char *argument) {
  if (argument && *argument) return argument;
  if (const char *env = std::getenv(kPluginEnv); env && *env) return env;
  return defaultPlugin();
}

std::string joined(const std::vector<std::string> &names) {
  std::string out;
  for (const auto &name : names) out += (out.empty() ? "" : ", ") + name;
  return out.empty() ? "none" : out;
}

void checkLimits(const char *kind, const marsnav_dart_limits &l) {
  const double pairs[3][2] = {{l.min_velocity, l.max_velocity},
                              {l.min_acceleration, l.max_acceleration},
                              {l.min_jerk, l.max_jerk}};
  const char *names[3] = {"velocity", "acceleration", "jerk"};
  for (int i = 0; i < 3; ++i) {
    if (std::isnan(pairs[i][0]) || std::isnan(pairs[i][1]) || pairs[i][0] > pairs[i][1]) {
      std::ostringstream out;
      out << "DiffDrive " << kind << " " << names[i] << " limits [" << pairs[i][0] << ", "
          << pairs[i][1] << "] are not an interval (min <= max, no NaN)";
      throw Failure(MARSNAV_DART_EINVAL, out.str());
    }
  }
}

void configure(ignition::math::SpeedLimiter &limiter, const marsnav_dart_limits &l) {
  limiter.SetMinVelocity(l.min_velocity);
  limiter.SetMaxVelocity(l.max_velocity);
  limiter.SetMinAcceleration(l.min_acceleration);
  limiter.SetMaxAcceleration(l.max_acceleration);
  limiter.SetMinJerk(l.min_jerk);
  limiter.SetMaxJerk(l.max_jerk);
}

// Previous limited commands, as DiffDrivePrivate::last0Cmd / last1Cmd.
struct Twist {
  double lin = 0.0;
  double ang = 0.0;
};

// `seconds` as a whole number of `stepS` steps, at least `atLeast` (0 or 1) and at most
// kMaxStepsPerCall; otherwise the EINVAL naming the call, as marsnav.sim.timestep.whole_steps
// words it. The bound is checked on the double, before the conversion: 1e17 s would overflow
// int64_t (undefined; in practice a negative count, and a loop that never ran).
int64_t wholeSteps(const char *call, double seconds, double stepS, int64_t atLeast) {
  const double exact = seconds / stepS;
  const double whole = std::round(exact);
  if (!std::isfinite(exact) || exact < 0 || whole < static_cast<double>(atLeast) ||
      std::abs(exact - whole) > 1e-6) {
    std::ostringstream out;
    out << call << "(" << seconds << ") must be a " << (atLeast > 0 ? "positive" : "non-negative")
        << " multiple of the " << stepS << " s timestep";
    throw Failure(MARSNAV_DART_EINVAL, out.str());
  }
  if (whole > static_cast<double>(kMaxStepsPerCall)) {
    std::ostringstream out;
    out << call << "(" << seconds << ") is " << whole << " steps of the " << stepS
        << " s timestep, more than the " << kMaxStepsPerCall
        << " one call may run; advance in shorter calls";
    throw Failure(MARSNAV_DART_EINVAL, out.str());
  }
  return static_cast<int64_t>(whole);
}

// Remotery's settings, as far as this library touches them: the head of rmtSettings in the
// Remotery that ign-common4's profiler library bundles (profiler/src/Remotery/lib/Remotery.h:
// rmtU16 port; rmtBool reuse_open_port; rmtBool limit_connections_to_localhost; ...).
struct RemoterySettingsHead {
  unsigned short port;
  unsigned int reuse_open_port;
  unsigned int limit_connections_to_localhost;
};

// Debian builds the dartsim plugin with ign-common's profiler (IGN_PROFILE in ForwardStep), so
// the first step of a process starts Remotery, whose server listens on port 17815 of every
// interface: anyone on the network could connect to a simulation, and a second simulating
// process cannot bind the port and prints "Error launching Remotery" on stderr. ign-common sets
// no address (RemoteryProfilerImpl sets the port only from $RMT_PORT, and queue sizes, on the
// settings it gets from _rmt_Settings(), which initialises them once per process), so setting
// Remotery's own fields before the first step binds the server to 127.0.0.1 and, unless
// $RMT_PORT names a port to profile on, to a port the kernel picks (0): no two processes clash.
// A build without the profiler has no such symbol, and nothing listens.
void bindProfilerToLoopback() {
  static std::once_flag once;
  std::call_once(once, [] {
    // Already loaded with the plugin; this handle only finds it (and keeps it loaded).
    void *profiler = dlopen("libignition-common4-profiler.so.4", RTLD_NOW | RTLD_NOLOAD);
    if (!profiler) return;
    using Settings = RemoterySettingsHead *(*)();
    const auto settings = reinterpret_cast<Settings>(dlsym(profiler, "_rmt_Settings"));
    if (!settings) return;
    RemoterySettingsHead *head = settings();
    head->limit_connections_to_localhost = 1;
    if (!std::getenv("RMT_PORT")) head->port = 0;
  });
}

}  // namespace

struct marsnav_dart {
  // Members are destroyed bottom-up: the world before the engine, the engine before the plugin
  // instance, the plugin before the loader that holds its shared library.
  ignition::plugin::Loader loader;
  ignition::plugin::PluginPtr plugin;
  EnginePtr engine;
  WorldPtr world;
  gp::ForwardStep::Output output;
  gp::ForwardStep::State state;
  gp::ForwardStep::Input input;

  dart::simulation::WorldPtr dartWorld;
  dart::dynamics::SkeletonPtr roverSkeleton;  // for the per-step sanity check
  // Set when a step failed: the world is never stepped again. `inconsistent` when the failure
  // unwound through DART's step (an ODE error): such a world is never freed (that could crash).
  std::string failure;
  bool inconsistent = false;
  std::string collisionDetector, solver;  // in use, as the features report them

  std::string source;
  std::string roverName;
  std::vector<std::string> sdfJointNames;  // for error messages (dartsim adds a free joint)
  LinkPtr canonical;
  Eigen::Isometry3d modelInCanonical = Eigen::Isometry3d::Identity();
  std::chrono::steady_clock::duration step{};
  double stepS = 0.0;
  int64_t steps = 0;

  // DiffDrive
  bool driven = false;
  std::vector<JointPtr> leftJoints, rightJoints;
  double separation = 1.0, radius = 0.2;
  ignition::math::SpeedLimiter limiterLin, limiterAng;
  Twist target, last0, last1;
  double leftSpeed = 0.0, rightSpeed = 0.0;

  // Contacts: collision shapes (DART shape nodes) of the rover's links and of the obstacles
  // (every other model's, but the ground planes). The name vectors are filled once in create and
  // never grow, so the c_str() pointers handed out in contacts stay valid.
  std::unordered_map<ShapeNodeKey, std::size_t> roverLinkOfShape, obstacleOfShape;
  std::vector<std::string> linkNames, obstacleNames;
  std::vector<LinkPtr> roverLinks;  // in linkNames' order
  std::size_t lastStepContacts = 0;  // every contact point of the last step (all pairs)
  std::vector<int64_t> lastTouch;  // step of the last touch per (link, obstacle); -1: never
  int64_t gapSteps = 1, contactSteps = 0;
  std::vector<marsnav_dart_contact> contacts;

  int64_t trailEvery = 1;
  std::vector<double> trail;  // x0, y0, x1, y1, ...

  // Recorded states for video: every stateEvery steps (0: off), time, trail length and the
  // kPoseDoubles of every rover link.
  int64_t stateEvery = 0;
  std::vector<double> states;

  // text == nullptr: read the file `path`; else parse text, naming it `path` in errors.
  void load(const std::string &path, const char *text, const std::string &rover,
            const std::string &pluginFile);
  void loadEngine(const std::string &pluginFile);
  void configureWorld(const sdf::Physics *physics);
  void indexShapes(const sdf::World &sdfWorld);
  void checkInertia() const;
  void setDrive(const std::vector<std::string> &left, const std::vector<std::string> &right,
                const marsnav_dart_drive &drive);
  std::vector<JointPtr> findJoints(const std::vector<std::string> &names, const char *side);
  void command(double linear, double angular);
  void advance(double seconds);
  void advanceSteps(int64_t n);
  void stepOnce();
  void checkState() const;
  void updateDrive();
  void checkContacts();
  void recordStates(double periodS);
  void keepState();
  std::size_t stateSize() const { return 2 + kPoseDoubles * roverLinks.size(); }
  void linkPoses(double *out) const;
  Eigen::Isometry3d modelPose() const;
  void pose(double out[3]) const;
};

void marsnav_dart::loadEngine(const std::string &pluginFile) {
  if (!std::filesystem::exists(pluginFile)) {
    throw Failure(MARSNAV_DART_EENGINE,
                  "dartsim plugin not found: " + pluginFile +
                      " (install libignition-physics5-dartsim-plugin5, or set " + kPluginEnv + ")");
  }
  const bool loaded = !loader.LoadLib(pluginFile).empty();
  if (loaded) bindProfilerToLoopback();  // before the first step starts the profiler
  if (!loaded) {
    // The Loader only prints why; dlopen says it again, for the message.
    std::string why = "it exports no ignition plugins";
    if (void *library = dlopen(pluginFile.c_str(), RTLD_LAZY | RTLD_LOCAL)) {
      dlclose(library);
    } else if (const char *error = dlerror()) {
      why = error;
    }
    throw Failure(MARSNAV_DART_EENGINE, "could not load the physics plugin " + pluginFile + ": " + why);
  }
  const auto names = gp::FindFeatures3d<Features>::From(loader);
  for (const std::string &name : names) {
    plugin = loader.Instantiate(name);
    if (!plugin) continue;
    engine = gp::RequestEngine3d<Features>::From(plugin);
    if (engine) return;
  }
  // Name what is missing, as Gazebo's Physics system does.
  std::string missing;
  for (const std::string &name : loader.AllPlugins()) {
    auto candidate = loader.Instantiate(name);
    if (!candidate) continue;
    std::vector<std::string> features;
    for (const auto &f : gp::RequestEngine3d<Features>::MissingFeatureNames(candidate))
      features.push_back(demangled(f));
    missing += (missing.empty() ? "" : "; ") + name + " lacks " + joined(features);
  }
  throw Failure(MARSNAV_DART_EENGINE,
                "no physics engine in " + pluginFile + " offers the features marsnav_dart needs: " +
                    (missing.empty() ? std::string("it holds no physics plugin") : missing));
}

void marsnav_dart::load(const std::string &path, const char *text, const std::string &rover,
                        const std::string &pluginFile) {
  source = path;
  roverName = rover;
  if (!text && !std::filesystem::is_regular_file(path))
    throw Failure(MARSNAV_DART_EWORLD, "world file not found: " + path);

  // 1. The world, as Gazebo reads it: sdformat DOM with its frame semantics.
  sdf::Root root;
  sdf::Errors errors;
  std::string detail;
  {
    SdfConsoleCapture console;
    errors = text ? root.LoadSdfString(text) : root.Load(path);
    detail = console.firstMessage();
    if (errors.empty()) console.replay();
  }
  if (!errors.empty()) throw Failure(MARSNAV_DART_EWORLD, describe(path, errors, detail));
  if (root.WorldCount() != 1) {
    throw Failure(MARSNAV_DART_EWORLD, path + ": expected exactly one <world>, found " +
                                           std::to_string(root.WorldCount()));
  }
  const sdf::World *sdfWorld = root.WorldByIndex(0);
  const sdf::Physics *physics = sdfWorld->PhysicsDefault();
  const double maxStep = physics ? physics->MaxStepSize() : 0.001;
  if (!(maxStep >= kMinStepS && maxStep <= kMaxStepS)) {
    std::ostringstream out;
    out << path << ": <physics><max_step_size> " << maxStep << " s is outside [" << kMinStepS
        << ", " << kMaxStepS << "] s (a smaller step makes a run take hours, a larger one skips "
        << "DiffDrive's ramps)";
    throw Failure(MARSNAV_DART_EWORLD, out.str());
  }
  // gz-sim keeps the step as a steady_clock duration (integer nanoseconds); so do we.
  step = std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(maxStep));
  stepS = std::chrono::duration<double>(step).count();
  input.Get<std::chrono::steady_clock::duration>() = step;

  const sdf::Model *sdfRover = sdfWorld->ModelByName(rover);
  if (!sdfRover) {
    std::vector<std::string> models;
    for (uint64_t i = 0; i < sdfWorld->ModelCount(); ++i)
      models.push_back(sdfWorld->ModelByIndex(i)->Name());
    throw Failure(MARSNAV_DART_EWORLD, path + ": no model named '" + rover + "' (models: " +
                                           joined(models) + ")");
  }
  for (uint64_t j = 0; j < sdfRover->JointCount(); ++j)
    sdfJointNames.push_back(sdfRover->JointByIndex(j)->Name());
  if (sdfRover->Static())
    throw Failure(MARSNAV_DART_EWORLD, path + ": model '" + rover + "' is static; it cannot drive");
  const sdf::Link *sdfCanonical = sdfRover->CanonicalLink();
  if (!sdfCanonical)
    throw Failure(MARSNAV_DART_EWORLD, path + ": model '" + rover + "' has no links");
  // PosePublisher reports the model frame, which is rigidly attached to the canonical link;
  // sdformat resolves where the link sits in the model frame (relative_to chains included).
  ignition::math::Pose3d linkInModel;
  const sdf::Errors poseErrors = sdfCanonical->SemanticPose().Resolve(linkInModel, "__model__");
  if (!poseErrors.empty()) throw Failure(MARSNAV_DART_EWORLD, describe(path, poseErrors));
  modelInCanonical = ignition::math::eigen3::convert(linkInModel).inverse();

  // 2. The engine, then the world built in it, configured as gz-sim configures it.
  loadEngine(pluginFile);
  world = engine->ConstructWorld(*sdfWorld);
  if (!world) throw Failure(MARSNAV_DART_EWORLD, path + ": dartsim could not construct the world");
  dartWorld = world->GetDartsimWorld();
  if (!dartWorld) throw Failure(MARSNAV_DART_EENGINE, path + ": the plugin returned no DART world");
  roverSkeleton = dartWorld->getSkeleton(rover);
  if (!roverSkeleton)
    throw Failure(MARSNAV_DART_EENGINE, path + ": dartsim built no skeleton '" + rover + "'");
  configureWorld(physics);
  checkInertia();

  ModelPtr model = world->GetModel(rover);
  if (!model) throw Failure(MARSNAV_DART_EWORLD, path + ": dartsim built no model '" + rover + "'");
  canonical = model->GetLink(sdfCanonical->Name());
  if (!canonical) {
    throw Failure(MARSNAV_DART_EWORLD,
                  path + ": dartsim built no canonical link '" + sdfCanonical->Name() + "'");
  }
  for (std::size_t l = 0; l < model->GetLinkCount(); ++l) {
    roverLinks.push_back(model->GetLink(l));
    linkNames.push_back(roverLinks.back()->GetName());
  }

  // 3. Which collision shapes are the rover's links and which are obstacles.
  indexShapes(*sdfWorld);
  lastTouch.assign(linkNames.size() * obstacleNames.size(), -1);
  gapSteps = std::max<int64_t>(1, std::llround(kContactGapS / stepS));
  trailEvery = std::max<int64_t>(1, std::llround(kTrailPeriodS / stepS));

  double p[3];
  pose(p);
  trail = {p[0], p[1]};
}

void marsnav_dart::configureWorld(const sdf::Physics *physics) {
  // gz-sim (SdfEntityCreator.cc) reads <physics><dart><collision_detector> and
  // <dart><solver><solver_type> into components, and Physics.cc hands them to these features;
  // without them dartsim keeps what its ConstructEmptyWorld chose (ODE, Dantzig). A name dartsim
  // does not know is refused here (Gazebo would log it and keep the default).
  const sdf::ElementPtr element = physics ? physics->Element() : nullptr;
  if (element && element->HasElement("dart")) {
    const sdf::ElementPtr dart = element->GetElement("dart");
    if (dart->HasElement("collision_detector")) {
      const std::string wanted = dart->Get<std::string>("collision_detector");
      if (wanted != "ode" && wanted != "bullet" && wanted != "fcl" && wanted != "dart") {
        throw Failure(MARSNAV_DART_EWORLD, source + ": <dart><collision_detector> '" + wanted +
                                               "' is not one dartsim offers (ode, bullet, fcl, dart)");
      }
      world->SetCollisionDetector(wanted);
    }
    if (dart->HasElement("solver") && dart->GetElement("solver")->HasElement("solver_type")) {
      const std::string wanted = dart->GetElement("solver")->Get<std::string>("solver_type");
      if (wanted != "dantzig" && wanted != "DantzigBoxedLcpSolver" && wanted != "pgs" &&
          wanted != "PgsBoxedLcpSolver") {
        throw Failure(MARSNAV_DART_EWORLD, source + ": <dart><solver><solver_type> '" + wanted +
                                               "' is not one dartsim offers (dantzig, pgs)");
      }
      world->SetSolver(wanted);
    }
  }
  collisionDetector = world->GetCollisionDetector();
  solver = world->GetSolver();
}

void marsnav_dart::checkInertia() const {
  for (std::size_t i = 0; i < dartWorld->getNumSkeletons(); ++i) {
    const dart::dynamics::SkeletonPtr skeleton = dartWorld->getSkeleton(i);
    if (!skeleton->isMobile()) continue;  // a static model: no dynamics, no LCP rows of its own
    for (std::size_t b = 0; b < skeleton->getNumBodyNodes(); ++b) {
      const dart::dynamics::BodyNode *body = skeleton->getBodyNode(b);
      const Eigen::Matrix3d moment = body->getInertia().getMoment();
      const double smallest = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(moment).eigenvalues()(0);
      if (body->getMass() >= kMinLinkMassKg && smallest >= kMinLinkInertiaKgM2) continue;
      std::ostringstream out;
      out << source << ": model '" << skeleton->getName() << "' link '" << body->getName()
          << "': mass " << body->getMass() << " kg, smallest principal moment " << smallest
          << " kg m^2; a moving link needs at least " << kMinLinkMassKg << " kg and "
          << kMinLinkInertiaKgM2 << " kg m^2, or the physics solver breaks down";
      throw Failure(MARSNAV_DART_EWORLD, out.str());
    }
  }
}

void marsnav_dart::indexShapes(const sdf::World &sdfWorld) {
  // dartsim names each model's skeleton after the model, each link's body node after the link,
  // and each collision's shape node "<link>:<collision>" (SDFFeatures.cc, AttachSdfCollision);
  // the collision shapes are the shape nodes with a CollisionAspect. The ground is every
  // <plane> collision (dartsim builds it as a 2100 m box, so it is found in the SDF, by name).
  std::unordered_set<std::string> ground;  // "<model>\n<link>:<collision>"
  for (uint64_t m = 0; m < sdfWorld.ModelCount(); ++m) {
    const sdf::Model *model = sdfWorld.ModelByIndex(m);
    for (uint64_t l = 0; l < model->LinkCount(); ++l) {
      const sdf::Link *link = model->LinkByIndex(l);
      for (uint64_t c = 0; c < link->CollisionCount(); ++c) {
        const sdf::Collision *collision = link->CollisionByIndex(c);
        if (collision->Geom() && collision->Geom()->Type() == sdf::GeometryType::PLANE)
          ground.insert(model->Name() + "\n" + link->Name() + ":" + collision->Name());
      }
    }
  }
  for (std::size_t i = 0; i < dartWorld->getNumSkeletons(); ++i) {
    const dart::dynamics::SkeletonPtr skeleton = dartWorld->getSkeleton(i);
    const std::string &name = skeleton->getName();
    const bool isRover = name == roverName;
    const std::size_t obstacle = obstacleNames.size();  // this model's index, if it is one
    for (std::size_t b = 0; b < skeleton->getNumBodyNodes(); ++b) {
      const dart::dynamics::BodyNode *body = skeleton->getBodyNode(b);
      std::size_t link = 0;
      if (isRover) {
        const auto found = std::find(linkNames.begin(), linkNames.end(), body->getName());
        if (found == linkNames.end()) {
          throw Failure(MARSNAV_DART_EENGINE, source + ": dartsim body '" + body->getName() +
                                                  "' is no link of model '" + roverName + "'");
        }
        link = static_cast<std::size_t>(found - linkNames.begin());
      }
      for (const dart::dynamics::ShapeNode *shape :
           body->getShapeNodesWith<dart::dynamics::CollisionAspect>()) {
        if (isRover) {
          roverLinkOfShape[shape] = link;
        } else if (!ground.count(name + "\n" + shape->getName())) {
          obstacleOfShape[shape] = obstacle;
          if (obstacleNames.size() == obstacle) obstacleNames.push_back(name);
        }
      }
    }
  }
}

std::vector<JointPtr> marsnav_dart::findJoints(const std::vector<std::string> &names,
                                               const char *side) {
  ModelPtr model = world->GetModel(roverName);
  if (names.empty())
    throw Failure(MARSNAV_DART_EWORLD, source + ": DiffDrive needs at least one <" + side + ">");
  std::vector<JointPtr> joints;
  for (const std::string &name : names) {
    JointPtr joint = model->GetJoint(name);
    if (!joint) {
      throw Failure(MARSNAV_DART_EWORLD, source + ": DiffDrive <" + side + "> '" + name +
                                             "' is not a joint of model '" + roverName +
                                             "' (joints: " + joined(sdfJointNames) + ")");
    }
    if (joint->GetDegreesOfFreedom() != 1) {
      throw Failure(MARSNAV_DART_EWORLD,
                    source + ": DiffDrive <" + side + "> '" + name + "' has " +
                        std::to_string(joint->GetDegreesOfFreedom()) +
                        " degrees of freedom; a wheel joint needs exactly one");
    }
    joints.push_back(joint);
  }
  return joints;
}

void marsnav_dart::setDrive(const std::vector<std::string> &left,
                            const std::vector<std::string> &right,
                            const marsnav_dart_drive &drive) {
  if (!(drive.wheel_separation_m > 0.0) || !std::isfinite(drive.wheel_separation_m) ||
      !(drive.wheel_radius_m > 0.0) || !std::isfinite(drive.wheel_radius_m)) {
    throw Failure(MARSNAV_DART_EINVAL, "DiffDrive wheel_separation and wheel_radius must be "
                                       "finite and > 0");
  }
  checkLimits("linear", drive.linear);
  checkLimits("angular", drive.angular);
  // Look every joint up before changing anything, so a failure leaves the old drive intact.
  auto l = findJoints(left, "left_joint");
  auto r = findJoints(right, "right_joint");
  leftJoints = std::move(l);
  rightJoints = std::move(r);
  separation = drive.wheel_separation_m;
  radius = drive.wheel_radius_m;
  configure(limiterLin, drive.linear);
  configure(limiterAng, drive.angular);
  driven = true;
}

void marsnav_dart::command(double linear, double angular) {
  if (!std::isfinite(linear) || !std::isfinite(angular)) {
    std::ostringstream out;
    out << "DiffDrive command must be finite, got linear=" << linear << ", angular=" << angular
        << "; the previous command stays in force";
    throw Failure(MARSNAV_DART_EINVAL, out.str());
  }
  target = {linear, angular};
}

void marsnav_dart::updateDrive() {
  // DiffDrivePrivate::UpdateVelocity, verbatim in substance.
  double lin = target.lin, ang = target.ang;
  limiterLin.Limit(lin, last0.lin, last1.lin, step);
  limiterAng.Limit(ang, last0.ang, last1.ang, step);
  last1 = last0;
  last0 = {lin, ang};
  rightSpeed = (lin + ang * separation / 2.0) / radius;
  leftSpeed = (lin - ang * separation / 2.0) / radius;
}

void marsnav_dart::stepOnce() {
  if (driven) {
    // DART clears servo commands after every step, so they are written every step, as
    // Gazebo's Physics system does from the JointVelocityCmd components.
    for (auto &joint : leftJoints) joint->SetVelocityCommand(0, leftSpeed);
    for (auto &joint : rightJoints) joint->SetVelocityCommand(0, rightSpeed);
  }
  try {
    world->Step(output, state, input);
  } catch (...) {
    inconsistent = true;
    throw;
  }
  ++steps;
  checkState();
  if (driven) updateDrive();
  checkContacts();
  if (steps % trailEvery == 0) {
    double p[3];
    pose(p);
    trail.push_back(p[0]);
    trail.push_back(p[1]);
  }
  if (stateEvery && steps % stateEvery == 0) keepState();
}

void marsnav_dart::checkState() const {
  // Before the next step's collision pass: non-finite or far-off states are refused here, with a
  // message, instead of reaching DART's assertions or ODE's (both abort the process).
  const Eigen::VectorXd q = roverSkeleton->getPositions(), v = roverSkeleton->getVelocities();
  double worst = 0.0;
  for (std::size_t b = 0; b < roverSkeleton->getNumBodyNodes(); ++b)
    worst = std::max(worst, roverSkeleton->getBodyNode(b)->getWorldTransform().translation().norm());
  if (q.allFinite() && v.allFinite() && worst <= kMaxDistanceM) return;
  std::ostringstream out;
  out << "the simulation diverged at t = " << static_cast<double>(steps) * stepS << " s: the rover's "
      << (!q.allFinite() || !v.allFinite() ? std::string("state is not finite")
                                           : "links are " + std::to_string(worst) +
                                                 " m from the origin (limit " +
                                                 std::to_string(kMaxDistanceM) + " m)")
      << "; check the commands and the world's DiffDrive limits";
  throw Failure(MARSNAV_DART_EDIVERGED, out.str());
}

void marsnav_dart::recordStates(double periodS) {
  stateEvery = wholeSteps("record_states", periodS, stepS, 1);
  keepState();
}

void marsnav_dart::keepState() {
  const std::size_t at = states.size();
  states.resize(at + stateSize());
  states[at] = static_cast<double>(steps) * stepS;
  states[at + 1] = static_cast<double>(trail.size() / 2);
  linkPoses(states.data() + at + 2);
}

void marsnav_dart::linkPoses(double *out) const {
  for (const LinkPtr &link : roverLinks) {
    const Eigen::Isometry3d t = link->FrameDataRelativeToWorld().pose;
    const Eigen::Quaterniond q(t.rotation());
    const double values[kPoseDoubles] = {t.translation().x(), t.translation().y(),
                                         t.translation().z(), q.w(), q.x(), q.y(), q.z()};
    out = std::copy(values, values + kPoseDoubles, out);
  }
}

void marsnav_dart::checkContacts() {
  // The contacts of this step as DART's constraint solver found them: the list that dartsim's
  // GetContactsFromLastStep converts one by one into ign-physics contacts (with a CompositeData
  // each), read in place. Shape-node pointers identify the rover links and obstacles exactly.
  const dart::collision::CollisionResult &result = dartWorld->getLastCollisionResult();
  lastStepContacts = result.getNumContacts();
  if (obstacleOfShape.empty()) return;
  const std::size_t firstNew = contacts.size();
  bool touching = false;
  for (std::size_t i = 0; i < lastStepContacts; ++i) {
    const dart::collision::Contact &contact = result.getContact(i);
    const ShapeNodeKey a = contact.collisionObject1->getShapeFrame()->asShapeNode();
    const ShapeNodeKey b = contact.collisionObject2->getShapeFrame()->asShapeNode();
    auto link = roverLinkOfShape.find(a);
    auto obstacle = obstacleOfShape.find(b);
    if (link == roverLinkOfShape.end() || obstacle == obstacleOfShape.end()) {
      link = roverLinkOfShape.find(b);
      obstacle = obstacleOfShape.find(a);
      if (link == roverLinkOfShape.end() || obstacle == obstacleOfShape.end()) continue;
    }
    touching = true;
    int64_t &last = lastTouch[link->second * obstacleNames.size() + obstacle->second];
    const bool onset = last < 0 || steps - last > gapSteps;
    last = steps;
    if (!onset) continue;
    marsnav_dart_contact out{};
    out.time_s = static_cast<double>(steps) * stepS;
    out.boulder = obstacleNames[obstacle->second].c_str();
    out.link = linkNames[link->second].c_str();
    for (int k = 0; k < 3; ++k) out.position[k] = contact.point[k];
    out.depth_m = std::max(0.0, contact.penetrationDepth);
    contacts.push_back(out);
  }
  // The engine's contact order follows memory layout, which differs from run to run; sort one
  // step's onsets by name so that the same run reports the same list.
  std::sort(contacts.begin() + firstNew, contacts.end(), [](const auto &x, const auto &y) {
    const int byLink = std::strcmp(x.link, y.link);
    return byLink != 0 ? byLink < 0 : std::strcmp(x.boulder, y.boulder) < 0;
  });
  if (touching) ++contactSteps;
}

void marsnav_dart::advance(double seconds) { advanceSteps(wholeSteps("advance", seconds, stepS, 0)); }

void marsnav_dart::advanceSteps(int64_t n) {
  if (!failure.empty()) {
    throw Failure(MARSNAV_DART_EPHYSICS,
                  "this world failed earlier and cannot step again (" + failure + "); build a new one");
  }
  if (n < 0 || n > kMaxStepsPerCall) {
    throw Failure(MARSNAV_DART_EINVAL, "advance_steps(" + std::to_string(n) + ") must be within [0, " +
                                           std::to_string(kMaxStepsPerCall) + "] steps");
  }
  // The recorded states' budget, checked before a step is taken, so that a refusal leaves the
  // world as it was.
  if (stateEvery) {
    const std::size_t kept = states.size() / stateSize();
    const std::size_t more = static_cast<std::size_t>((steps % stateEvery + n) / stateEvery);
    if ((kept + more) * stateSize() * sizeof(double) > kMaxStateBytes) {
      throw Failure(MARSNAV_DART_EINVAL,
                    "recording " + std::to_string(kept + more) + " states would take more than " +
                        std::to_string(kMaxStateBytes >> 20) +
                        " MiB; record them less often (record_states with a longer period)");
    }
  }
  try {
    for (int64_t i = 0; i < n; ++i) stepOnce();
  } catch (const std::exception &error) {
    failure = error.what();
    throw;
  } catch (...) {
    failure = "unknown exception";
    throw;
  }
  // No pose check here: checkState() has refused any non-finite state after each step.
}

Eigen::Isometry3d marsnav_dart::modelPose() const {
  return canonical->FrameDataRelativeToWorld().pose * modelInCanonical;
}

void marsnav_dart::pose(double out[3]) const {
  const Eigen::Isometry3d t = modelPose();
  const Eigen::Matrix3d r = t.rotation();
  out[0] = t.translation().x();
  out[1] = t.translation().y();
  out[2] = std::atan2(r(1, 0), r(0, 0));
}

// --- the C ABI ----------------------------------------------------------------------------

namespace {

int nullHandle() { return record(MARSNAV_DART_EINVAL, "marsnav_dart: NULL handle"); }

std::vector<std::string> names(const char *const *items, size_t n, const char *what) {
  if (n && !items) throw Failure(MARSNAV_DART_EINVAL, std::string("NULL ") + what + " array");
  std::vector<std::string> out;
  for (size_t i = 0; i < n; ++i) {
    if (!items[i]) throw Failure(MARSNAV_DART_EINVAL, std::string("NULL name in ") + what);
    out.emplace_back(items[i]);
  }
  return out;
}

marsnav_dart *create(const char *source, const char *text, const char *rover,
                     const char *plugin) {
  marsnav_dart *out = nullptr;
  guarded([&] {
    installOdeHandlers();
    // A world that failed to load is freed inside guarded(), so its teardown cannot throw
    // across the ABI either.
    auto sim = std::make_unique<marsnav_dart>();
    sim->load(source, text, rover, pluginPath(plugin));
    out = sim.release();
  });
  return out;
}

}  // namespace

extern "C" {

int marsnav_dart_abi_version(void) { return MARSNAV_DART_ABI_VERSION; }

const char *marsnav_dart_last_error(void) { return g_error.c_str(); }

int marsnav_dart_last_status(void) { return g_status; }

const char *marsnav_dart_default_plugin(void) {
  static const std::string path = defaultPlugin();
  return path.c_str();
}

marsnav_dart *marsnav_dart_create(const char *world_path, const char *rover_model,
                                  const char *plugin_path) {
  if (!world_path || !rover_model) {
    record(MARSNAV_DART_EINVAL, "marsnav_dart_create: world_path and rover_model are required");
    return nullptr;
  }
  return create(world_path, nullptr, rover_model, plugin_path);
}

marsnav_dart *marsnav_dart_create_text(const char *sdf_text, const char *source_name,
                                       const char *rover_model, const char *plugin_path) {
  if (!sdf_text || !rover_model) {
    record(MARSNAV_DART_EINVAL, "marsnav_dart_create_text: sdf_text and rover_model are required");
    return nullptr;
  }
  return create(source_name && *source_name ? source_name : "<world>", sdf_text, rover_model,
                plugin_path);
}

void marsnav_dart_destroy(marsnav_dart *sim) {
  // A world whose step failed inside the engine is left allocated (marsnav_dart::inconsistent).
  if (sim && !sim->inconsistent) delete sim;
}

int marsnav_dart_set_drive(marsnav_dart *sim, const char *const *left_joints, size_t n_left,
                           const char *const *right_joints, size_t n_right,
                           const marsnav_dart_drive *drive) {
  if (!sim) return nullHandle();
  return guarded([&] {
    if (!drive) throw Failure(MARSNAV_DART_EINVAL, "marsnav_dart_set_drive: NULL drive");
    sim->setDrive(names(left_joints, n_left, "left_joints"),
                  names(right_joints, n_right, "right_joints"), *drive);
  });
}

int marsnav_dart_command(marsnav_dart *sim, double linear_m_s, double angular_rad_s) {
  if (!sim) return nullHandle();
  return guarded([&] { sim->command(linear_m_s, angular_rad_s); });
}

int marsnav_dart_advance(marsnav_dart *sim, double seconds) {
  if (!sim) return nullHandle();
  return guarded([&] { sim->advance(seconds); });
}

int marsnav_dart_advance_steps(marsnav_dart *sim, long long steps) {
  if (!sim) return nullHandle();
  return guarded([&] { sim->advanceSteps(static_cast<int64_t>(steps)); });
}

int marsnav_dart_pose(const marsnav_dart *sim, double out_x_y_yaw[3]) {
  if (!sim) return nullHandle();
  if (!out_x_y_yaw) return record(MARSNAV_DART_EINVAL, "marsnav_dart_pose: NULL output");
  return guarded([&] { sim->pose(out_x_y_yaw); });
}

int marsnav_dart_limited(const marsnav_dart *sim, double out_linear_angular[2]) {
  if (!sim) return nullHandle();
  if (!out_linear_angular) return record(MARSNAV_DART_EINVAL, "marsnav_dart_limited: NULL output");
  out_linear_angular[0] = sim->last0.lin;
  out_linear_angular[1] = sim->last0.ang;
  return MARSNAV_DART_OK;
}

double marsnav_dart_time(const marsnav_dart *sim) {
  return sim ? static_cast<double>(sim->steps) * sim->stepS : NAN;
}

double marsnav_dart_step_size(const marsnav_dart *sim) { return sim ? sim->stepS : NAN; }

size_t marsnav_dart_contact_count(const marsnav_dart *sim) { return sim ? sim->contacts.size() : 0; }

int marsnav_dart_get_contact(const marsnav_dart *sim, size_t index, marsnav_dart_contact *out) {
  if (!sim) return nullHandle();
  if (!out) return record(MARSNAV_DART_EINVAL, "marsnav_dart_get_contact: NULL output");
  if (index >= sim->contacts.size()) {
    return record(MARSNAV_DART_EINVAL, "contact index " + std::to_string(index) +
                                           " out of range (" +
                                           std::to_string(sim->contacts.size()) + " contacts)");
  }
  *out = sim->contacts[index];
  return MARSNAV_DART_OK;
}

double marsnav_dart_contact_time(const marsnav_dart *sim) {
  return sim ? static_cast<double>(sim->contactSteps) * sim->stepS : NAN;
}

size_t marsnav_dart_step_contacts(const marsnav_dart *sim) { return sim ? sim->lastStepContacts : 0; }

const char *marsnav_dart_collision_detector(const marsnav_dart *sim) {
  return sim ? sim->collisionDetector.c_str() : "";
}

const char *marsnav_dart_solver(const marsnav_dart *sim) { return sim ? sim->solver.c_str() : ""; }

size_t marsnav_dart_trail_count(const marsnav_dart *sim) { return sim ? sim->trail.size() / 2 : 0; }

size_t marsnav_dart_trail(const marsnav_dart *sim, size_t start, double *xy, size_t max_points) {
  if (!sim || !xy) return 0;
  const size_t count = sim->trail.size() / 2;
  if (start >= count) return 0;
  const size_t n = std::min(max_points, count - start);
  std::copy_n(sim->trail.data() + 2 * start, 2 * n, xy);
  return n;
}

size_t marsnav_dart_link_count(const marsnav_dart *sim) { return sim ? sim->roverLinks.size() : 0; }

const char *marsnav_dart_link_name(const marsnav_dart *sim, size_t index) {
  if (!sim) {
    nullHandle();
    return nullptr;
  }
  if (index >= sim->linkNames.size()) {
    record(MARSNAV_DART_EINVAL, "link index " + std::to_string(index) + " out of range (" +
                                    std::to_string(sim->linkNames.size()) + " links)");
    return nullptr;
  }
  return sim->linkNames[index].c_str();
}

int marsnav_dart_link_poses(const marsnav_dart *sim, double *out) {
  if (!sim) return nullHandle();
  if (!out) return record(MARSNAV_DART_EINVAL, "marsnav_dart_link_poses: NULL output");
  return guarded([&] { sim->linkPoses(out); });
}

int marsnav_dart_record_states(marsnav_dart *sim, double period_s) {
  if (!sim) return nullHandle();
  return guarded([&] { sim->recordStates(period_s); });
}

size_t marsnav_dart_state_count(const marsnav_dart *sim) {
  return sim ? sim->states.size() / sim->stateSize() : 0;
}

size_t marsnav_dart_states(const marsnav_dart *sim, size_t start, double *out, size_t max_states) {
  if (!sim || !out) return 0;
  const size_t size = sim->stateSize(), count = sim->states.size() / size;
  if (start >= count) return 0;
  const size_t n = std::min(max_states, count - start);
  std::copy_n(sim->states.data() + start * size, n * size, out);
  return n;
}

}  // extern "C"
