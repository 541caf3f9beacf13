// calibctl session create|list|show|seal|delete.

#include <CLI/CLI.hpp>
#include <iostream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "client/cli_common.h"

namespace calib::calibctl {
namespace {

struct CreateFlags {
  std::string robot;
  std::string session_id;
  std::string kind;
  std::vector<std::string> fingertips;
  std::string description;
  std::string request_id;
};

std::string KindName(calib::v1::Session::Kind kind) {
  switch (kind) {
    case calib::v1::Session::TRACKING:
      return "tracking";
    case calib::v1::Session::LOOP_CLOSURE:
      return "loop-closure";
    default:
      return "unspecified";
  }
}

std::string StateName(calib::v1::Session::State state) {
  switch (state) {
    case calib::v1::Session::OPEN:
      return "open";
    case calib::v1::Session::SEALED:
      return "sealed";
    default:
      return "unspecified";
  }
}

std::string StreamLine(const calib::v1::StreamStats& stream, const char* unit) {
  if (stream.count() == 0) return absl::StrCat("0 ", unit);
  return absl::StrFormat("%d %s, %.3f .. %.3f s (span %.3f s), %.1f Hz", stream.count(), unit,
                         stream.first_timestamp_s(), stream.last_timestamp_s(), stream.span_s(),
                         stream.effective_rate_hz());
}

void PrintSession(const calib::v1::Session& session) {
  std::cout << session.name() << "\n";
  std::cout << "  kind:        " << KindName(session.kind());
  if (session.loop_fingertips_size() > 0) {
    std::cout << " (fingertips " << absl::StrJoin(session.loop_fingertips(), ", ") << ")";
  }
  std::cout << "\n";
  std::cout << "  state:       " << StateName(session.state()) << "\n";
  if (!session.description().empty()) {
    std::cout << "  description: " << session.description() << "\n";
  }
  std::cout << "  created:     " << FormatTime(session.create_time()) << "\n";
  if (session.state() == calib::v1::Session::SEALED) {
    std::cout << "  sealed:      " << FormatTime(session.seal_time()) << "\n";
  }
  const calib::v1::SessionStats& stats = session.stats();
  std::cout << "  batches:     " << stats.batches() << " (" << FormatBytes(stats.stored_bytes())
            << " stored)\n";
  std::cout << "  mocap:       " << StreamLine(stats.mocap(), "frames") << "\n";
  std::cout << "  sensors:     " << StreamLine(stats.sensors(), "samples") << "\n";

  if (stats.markers_size() > 0) {
    std::cout << "\nmarker visibility:\n";
    Table markers({"  MARKER", "VISIBLE FRAMES", "FRACTION"});
    for (const calib::v1::MarkerVisibility& marker : stats.markers()) {
      markers.AddRow({"  " + marker.marker_id(), absl::StrCat(marker.visible_frames()),
                      absl::StrFormat("%5.1f%%", 100 * marker.visible_fraction())});
    }
    markers.Print(std::cout);
  }
  if (stats.joints_size() > 0) {
    std::cout << "\njoint raw ranges:\n";
    Table joints({"  JOINT", "SAMPLES", "MIN RAW", "MAX RAW", "SPAN"});
    for (const calib::v1::JointRawRange& joint : stats.joints()) {
      const bool any = joint.samples() > 0;
      joints.AddRow({"  " + joint.joint(), absl::StrCat(joint.samples()),
                     any ? absl::StrCat(joint.min_raw()) : "-",
                     any ? absl::StrCat(joint.max_raw()) : "-",
                     any ? absl::StrCat(joint.max_raw() - joint.min_raw()) : "-"});
    }
    joints.Print(std::cout);
  }
}

absl::Status RunCreate(CommandContext& ctx, const CreateFlags& flags) {
  absl::StatusOr<std::string> parent = client::RobotName(flags.robot);
  if (!parent.ok()) return parent.status();
  calib::v1::CreateSessionRequest request;
  request.set_parent(*parent);
  request.set_session_id(flags.session_id);
  request.set_request_id(flags.request_id);
  calib::v1::Session* session = request.mutable_session();
  session->set_kind(flags.kind == "loop-closure" ? calib::v1::Session::LOOP_CLOSURE
                                                 : calib::v1::Session::TRACKING);
  for (const std::string& tip : flags.fingertips) session->add_loop_fingertips(tip);
  session->set_description(flags.description);

  absl::StatusOr<client::Connection*> connection = ctx.Connect();
  if (!connection.ok()) return connection.status();
  grpc::ClientContext context;
  ctx.Prepare(&context);
  calib::v1::Session created;
  absl::Status status =
      client::ToAbslStatus((*connection)->calib().CreateSession(&context, request, &created));
  if (!status.ok()) return status;
  if (ctx.flags.json) {
    PrintJson(created);
  } else {
    std::cout << "created " << created.name() << " (" << KindName(created.kind()) << ")\n";
  }
  return absl::OkStatus();
}

absl::Status RunList(CommandContext& ctx, const std::string& robot_arg) {
  absl::StatusOr<std::string> parent = client::RobotName(robot_arg);
  if (!parent.ok()) return parent.status();
  absl::StatusOr<client::Connection*> connection = ctx.Connect();
  if (!connection.ok()) return connection.status();
  calib::v1::ListSessionsResponse all;
  calib::v1::ListSessionsRequest request;
  request.set_parent(*parent);
  request.set_page_size(1000);
  do {
    grpc::ClientContext context;
    ctx.Prepare(&context);
    calib::v1::ListSessionsResponse page;
    absl::Status status =
        client::ToAbslStatus((*connection)->calib().ListSessions(&context, request, &page));
    if (!status.ok()) return status;
    for (calib::v1::Session& s : *page.mutable_sessions()) *all.add_sessions() = std::move(s);
    request.set_page_token(page.next_page_token());
  } while (!request.page_token().empty());

  if (ctx.flags.json) {
    PrintJson(all);
    return absl::OkStatus();
  }
  if (all.sessions_size() == 0) {
    std::cout << "no sessions in " << *parent << "\n";
    return absl::OkStatus();
  }
  Table table({"NAME", "KIND", "STATE", "MOCAP FRAMES", "SENSOR SAMPLES", "CREATED"});
  for (const calib::v1::Session& session : all.sessions()) {
    table.AddRow({session.name(), KindName(session.kind()), StateName(session.state()),
                  absl::StrCat(session.stats().mocap().count()),
                  absl::StrCat(session.stats().sensors().count()),
                  FormatTime(session.create_time())});
  }
  table.Print(std::cout);
  return absl::OkStatus();
}

// Show, seal and delete: one session name in, the session (or nothing) out.
enum class SessionVerb { kShow, kSeal, kDelete };

absl::Status RunOnSession(CommandContext& ctx, SessionVerb verb, const std::string& session_arg) {
  absl::StatusOr<std::string> name = client::SessionName(session_arg);
  if (!name.ok()) return name.status();
  absl::StatusOr<client::Connection*> connection = ctx.Connect();
  if (!connection.ok()) return connection.status();
  calib::v1::CalibService::Stub& stub = (*connection)->calib();
  grpc::ClientContext context;
  ctx.Prepare(&context);
  calib::v1::Session session;
  grpc::Status status;
  switch (verb) {
    case SessionVerb::kShow: {
      calib::v1::GetSessionRequest request;
      request.set_name(*name);
      status = stub.GetSession(&context, request, &session);
      break;
    }
    case SessionVerb::kSeal: {
      calib::v1::SealSessionRequest request;
      request.set_name(*name);
      status = stub.SealSession(&context, request, &session);
      break;
    }
    case SessionVerb::kDelete: {
      calib::v1::DeleteSessionRequest request;
      request.set_name(*name);
      google::protobuf::Empty empty;
      status = stub.DeleteSession(&context, request, &empty);
      if (status.ok() && ctx.flags.json) PrintJson(empty);
      if (status.ok() && !ctx.flags.json) std::cout << "deleted " << *name << "\n";
      return client::ToAbslStatus(status);
    }
  }
  if (!status.ok()) return client::ToAbslStatus(status);
  if (ctx.flags.json) {
    PrintJson(session);
  } else if (verb == SessionVerb::kSeal) {
    std::cout << "sealed " << session.name() << " (" << session.stats().mocap().count()
              << " mocap frames, " << session.stats().sensors().count() << " sensor samples)\n";
  } else {
    PrintSession(session);
  }
  return absl::OkStatus();
}

void AddSessionVerb(CLI::App* parent, CommandContext& ctx, SessionVerb verb, const char* name,
                    const char* description, const char* example) {
  auto session = std::make_shared<std::string>();
  CLI::App* cmd = parent->add_subcommand(name, description);
  cmd->add_option("SESSION", *session, "hand-1/s1 or robots/hand-1/sessions/s1")->required();
  SetExample(cmd, example);
  cmd->callback([&ctx, verb, session] {
    ctx.action = [&ctx, verb, session] { return RunOnSession(ctx, verb, *session); };
  });
}

}  // namespace

void AddSessionCommands(CLI::App& app, CommandContext& ctx) {
  CLI::App* session =
      app.add_subcommand("session", "Create, list, show, seal and delete recording sessions.");
  session->require_subcommand(1);
  SetExample(session, "  calibctl session list hand-1");

  auto flags = std::make_shared<CreateFlags>();
  CLI::App* create = session->add_subcommand("create", "Create a recording session of a robot.");
  create->add_option("ROBOT", flags->robot, "hand-1 or robots/hand-1")->required();
  create
      ->add_option("SESSION_ID", flags->session_id,
                   "1-63 chars of [a-z0-9-], starting with a letter")
      ->required();
  create
      ->add_option("--kind", flags->kind,
                   "tracking: free motion through the joint ranges; loop-closure: thumb tip "
                   "held against another fingertip")
      ->required()
      ->check(CLI::IsMember({"tracking", "loop-closure"}));
  create
      ->add_option("--fingertips", flags->fingertips,
                   "loop-closure: the two fingertips in contact, by name in the robot config")
      ->delimiter(',');
  create->add_option("--description", flags->description, "free text");
  create->add_option("--request-id", flags->request_id,
                     "idempotency key: retrying with the same id returns the first result");
  SetExample(create,
             "  calibctl session create hand-1 s1 --kind tracking --description 'range sweep'\n"
             "  calibctl session create hand-1 lc1 --kind loop-closure --fingertips th,ff");
  create->callback(
      [&ctx, flags] { ctx.action = [&ctx, flags] { return RunCreate(ctx, *flags); }; });

  auto list_robot = std::make_shared<std::string>();
  CLI::App* list = session->add_subcommand("list", "List the sessions of a robot.");
  list->add_option("ROBOT", *list_robot, "hand-1 or robots/hand-1")->required();
  SetExample(list, "  calibctl session list hand-1");
  list->callback([&ctx, list_robot] {
    ctx.action = [&ctx, list_robot] { return RunList(ctx, *list_robot); };
  });

  AddSessionVerb(session, ctx, SessionVerb::kShow, "show",
                 "Show a session and its statistics: frames per stream, span, rates, per-marker "
                 "visibility, per-joint raw range.",
                 "  calibctl session show hand-1/s1");
  AddSessionVerb(session, ctx, SessionVerb::kSeal, "seal",
                 "Seal a session: it becomes read-only and ready for calibration.",
                 "  calibctl session seal hand-1/s1");
  AddSessionVerb(session, ctx, SessionVerb::kDelete, "delete", "Delete a session and its samples.",
                 "  calibctl session delete hand-1/s1");
}

}  // namespace calib::calibctl
