// The "gphoto2" camera backend over libgphoto2 2.5.
//
// Threading: each body has its own ::Camera and its own GPContext, used only from its CameraWorker's
// thread. libgphoto2's port and abilities list loading (autodetect, camlib loading) and gp_camera_init
// / gp_camera_exit are not safe to run concurrently, so they hold one process-wide lock.
//
// Binding: the body is bound by its port ("usb:001,004"; "disk:/path" for the Directory Browse camera
// that tests use); its serial comes from the "serialnumber" / "eosserialnumber" config widget and the
// caller refuses a body that answers with another one.
#include <cstdio>
#include <optional>
#include <filesystem>
#include <fmt/format.h>
#include <gphoto2/gphoto2.h>

#include <algorithm>
#include <cstdlib>
#include <mutex>
#include <set>

#include "common/base/log.h"
#include "rigd/camera/camera.h"

namespace facerig::rigd {
namespace {

std::mutex& GlobalLock() {
  static std::mutex mu;
  return mu;
}

Status Gp(int rc, const std::string& what) {
  if (rc >= GP_OK) return OkStatus();
  ErrorCode code = ErrorCode::kIo;
  switch (rc) {
    case GP_ERROR_TIMEOUT: code = ErrorCode::kTimeout; break;
    case GP_ERROR_IO_USB_FIND:
    case GP_ERROR_MODEL_NOT_FOUND:
    case GP_ERROR_IO_LOCK:
    case GP_ERROR_CAMERA_BUSY: code = ErrorCode::kUnavailable; break;
    case GP_ERROR_FILE_NOT_FOUND:
    case GP_ERROR_DIRECTORY_NOT_FOUND: code = ErrorCode::kNotFound; break;
    case GP_ERROR_NO_SPACE: code = ErrorCode::kResourceExhausted; break;
    case GP_ERROR_BAD_PARAMETERS: code = ErrorCode::kInvalidArgument; break;
    default: break;
  }
  return MakeError(code, fmt::format("{}: {} ({})", what, gp_result_as_string(rc), rc));
}

// The device node of a libgphoto2 USB port path "usb:BBB,DDD" (/dev/bus/usb/BBB/DDD); nullopt for
// other ports (disk:, the generic "usb:").
std::optional<std::filesystem::path> UsbDeviceNode(const std::string& port) {
  unsigned bus = 0, dev = 0;
  char tail = 0;
  if (std::sscanf(port.c_str(), "usb:%u,%u%c", &bus, &dev, &tail) != 2) return std::nullopt;
  return std::filesystem::path(fmt::format("/dev/bus/usb/{:03d}/{:03d}", bus, dev));
}

class Gphoto2Camera : public Camera {
 public:
  explicit Gphoto2Camera(const CameraSpec& spec) : spec_(spec) {}
  ~Gphoto2Camera() override { Close(); }

  Result<CameraIdentity> Open() override {
    Close();
    auto id = OpenCamera();
    // A body that failed half-way (no port, init refused) is closed again: what libgphoto2 allocated
    // for it is freed, and Ready() does not take it for open.
    if (!id.ok()) Close();
    return id;
  }

  void Close() override {
    if (!cam_ && !ctx_) return;
    std::lock_guard lock(GlobalLock());
    if (cam_) {
      gp_camera_exit(cam_, ctx_);
      gp_camera_unref(cam_);
    }
    if (ctx_) gp_context_unref(ctx_);
    cam_ = nullptr;
    ctx_ = nullptr;
  }

  Result<CameraIdentity> OpenCamera() {
    std::lock_guard lock(GlobalLock());
    ctx_ = gp_context_new();
    FR_RETURN_IF_ERROR(Gp(gp_camera_new(&cam_), "gp_camera_new"));
    // Abilities: the configured model, or Directory Browse for disk: ports.
    CameraAbilitiesList* al = nullptr;
    FR_RETURN_IF_ERROR(Gp(gp_abilities_list_new(&al), "gp_abilities_list_new"));
    Status st = Gp(gp_abilities_list_load(al, ctx_), "loading camera drivers");
    std::string model = spec_.usb_port.rfind("disk:", 0) == 0 ? "Directory Browse" : spec_.model;
    int mi = st.ok() ? gp_abilities_list_lookup_model(al, model.c_str()) : -1;
    CameraAbilities abilities;
    if (st.ok() && mi < 0) st = MakeError(ErrorCode::kNotFound, fmt::format("libgphoto2 knows no model '{}'", model));
    if (st.ok()) st = Gp(gp_abilities_list_get_abilities(al, mi, &abilities), "abilities");
    gp_abilities_list_free(al);
    FR_RETURN_IF_ERROR(st);
    FR_RETURN_IF_ERROR(Gp(gp_camera_set_abilities(cam_, abilities), "gp_camera_set_abilities"));
    // Port.
    GPPortInfoList* pl = nullptr;
    FR_RETURN_IF_ERROR(Gp(gp_port_info_list_new(&pl), "gp_port_info_list_new"));
    st = Gp(gp_port_info_list_load(pl), "loading port drivers");
    int pi = st.ok() ? gp_port_info_list_lookup_path(pl, spec_.usb_port.c_str()) : -1;
    if (st.ok() && pi < 0) {
      st = MakeError(ErrorCode::kUnavailable, fmt::format("no port {} (is the body connected?)", spec_.usb_port));
    }
    GPPortInfo info;
    if (st.ok()) st = Gp(gp_port_info_list_get_info(pl, pi, &info), "port info");
    if (st.ok()) st = Gp(gp_camera_set_port_info(cam_, info), "gp_camera_set_port_info");
    gp_port_info_list_free(pl);
    FR_RETURN_IF_ERROR(st);
    // A body that is not on its port is told here, not by gp_camera_init: libgphoto2 2.5's init, when
    // it finds no USB device, decrements the camera's in-use count it never raised (CRS ->
    // CAMERA_UNUSED in gphoto2-camera.c), after which gp_camera_unref never frees the camera: ~7 kB
    // lost per attempt, and rigd retries missing bodies.
    if (auto dev = UsbDeviceNode(spec_.usb_port); dev && !std::filesystem::exists(*dev)) {
      return MakeError(ErrorCode::kUnavailable,
                       fmt::format("no device at {} ({} is absent; is the body connected?)", spec_.usb_port,
                                   dev->string()));
    }
    FR_RETURN_IF_ERROR(Gp(gp_camera_init(cam_, ctx_), fmt::format("connecting to {}", spec_.usb_port)));
    seen_.clear();
    poll_for_files_ = false;
    CameraIdentity id{"", model, spec_.usb_port};
    for (const char* name : {"serialnumber", "eosserialnumber"}) {
      if (auto v = GetText(name)) {
        id.serial = *v;
        break;
      }
    }
    // Baseline for card polling: what is on the card now is not "added".
    if (auto files = ListFiles(); files.ok()) {
      for (const auto& f : *files) seen_.insert(f.folder + "/" + f.name);
    }
    return id;
  }

  Result<CameraStatus> GetStatus() override {
    FR_RETURN_IF_ERROR(Ready());
    CameraStatus s;
    if (auto b = GetText("batterylevel")) s.battery_percent = std::atof(b->c_str());
    CameraStorageInformation* sis = nullptr;
    int n = 0;
    if (gp_camera_get_storageinfo(cam_, &sis, &n, ctx_) >= GP_OK) {
      double free_kb = 0;
      bool any = false;
      for (int i = 0; i < n; ++i) {
        if (sis[i].fields & GP_STORAGEINFO_FREESPACEKBYTES) {
          free_kb += static_cast<double>(sis[i].freekbytes);
          any = true;
        }
      }
      if (any) s.card_free_mb = free_kb / 1000.0;
      free(sis);
    }
    // The exposure settings pre-flight compares, and every key set through SetSetting (the drive mode),
    // which pre-flight reads back.
    std::set<std::string> keys = set_keys_;  // each read once: a read is a round trip to the body
    keys.insert({"iso", "shutterspeed", "aperture", "whitebalance", "imageformat", "viewfinder"});
    for (const std::string& key : keys) {
      if (auto v = GetText(key.c_str())) s.settings[key] = *v;
    }
    return s;
  }

  // libgphoto2 takes a widget's value in the widget's own C type: a toggle's and a date's as int, a
  // range's as float, the others as a string.
  Status SetSetting(const std::string& key, const std::string& value) override {
    FR_RETURN_IF_ERROR(Ready());
    CameraWidget* w = nullptr;
    FR_RETURN_IF_ERROR(Gp(gp_camera_get_single_config(cam_, key.c_str(), &w, ctx_), "reading " + key));
    CameraWidgetType type = GP_WIDGET_TEXT;
    Status st = Gp(gp_widget_get_type(w, &type), "type of " + key);
    if (st.ok()) {
      if (type == GP_WIDGET_TOGGLE || type == GP_WIDGET_DATE) {
        int v = 0;
        char* end = nullptr;
        if (type == GP_WIDGET_TOGGLE && (value == "on" || value == "On" || value == "true")) {
          v = 1;
        } else if (type == GP_WIDGET_TOGGLE && (value == "off" || value == "Off" || value == "false")) {
          v = 0;
        } else {
          v = static_cast<int>(std::strtol(value.c_str(), &end, 10));
          if (value.empty() || *end != '\0') {
            st = MakeError(
                ErrorCode::kInvalidArgument,
                fmt::format("{} takes {}, not '{}'", key, type == GP_WIDGET_TOGGLE ? "0 or 1" : "an integer", value));
          }
        }
        if (st.ok()) st = Gp(gp_widget_set_value(w, &v), "setting " + key);
      } else if (type == GP_WIDGET_RANGE) {
        char* end = nullptr;
        const float v = std::strtof(value.c_str(), &end);
        st = (end && *end == '\0' && !value.empty())
                 ? Gp(gp_widget_set_value(w, &v), "setting " + key)
                 : MakeError(ErrorCode::kInvalidArgument, fmt::format("{} takes a number, not '{}'", key, value));
      } else if (type == GP_WIDGET_TEXT || type == GP_WIDGET_RADIO || type == GP_WIDGET_MENU) {
        st = Gp(gp_widget_set_value(w, value.c_str()), "setting " + key);
      } else {
        st = MakeError(ErrorCode::kInvalidArgument, fmt::format("{} is not a settable value on this body", key));
      }
    }
    if (st.ok()) st = Gp(gp_camera_set_single_config(cam_, key.c_str(), w, ctx_), "writing " + key);
    gp_widget_free(w);
    if (st.ok()) set_keys_.insert(key);
    return st;
  }

  void SetPort(const std::string& port) override { spec_.usb_port = port; }

  Status TriggerCapture() override {
    FR_RETURN_IF_ERROR(Ready());
    return Gp(gp_camera_trigger_capture(cam_, ctx_), "trigger_capture");
  }

  Result<std::vector<CardFile>> ListFiles() override {
    FR_RETURN_IF_ERROR(Ready());
    std::vector<CardFile> out;
    FR_RETURN_IF_ERROR(Walk("/", 0, &out));
    std::sort(out.begin(), out.end(), [](const CardFile& a, const CardFile& b) {
      return a.folder != b.folder ? a.folder < b.folder : a.name < b.name;
    });
    return out;
  }

  Result<std::optional<CardFile>> WaitFileAdded(MonoNs deadline) override {
    FR_RETURN_IF_ERROR(Ready());
    if (poll_for_files_) return PollFileAdded(deadline);
    while (true) {
      MonoNs left = deadline - NowMono();
      if (left <= 0) return std::optional<CardFile>();
      CameraEventType type;
      void* data = nullptr;
      int ms = static_cast<int>(std::max<MonoNs>(1, std::min<MonoNs>(left / kNsPerMs, 1000)));
      int rc = gp_camera_wait_for_event(cam_, ms, &type, &data, ctx_);
      if (rc == GP_ERROR_NOT_SUPPORTED) {
        // Drivers without events (Directory Browse, some old bodies): watch the card listing instead.
        Logger("rigd.camera")->info("camera {}: no event support, polling the card for new files", spec_.position);
        poll_for_files_ = true;
        return PollFileAdded(deadline);
      }
      FR_RETURN_IF_ERROR(Gp(rc, "wait_for_event"));
      if (type == GP_EVENT_FILE_ADDED && data) {
        auto* p = static_cast<CameraFilePath*>(data);
        CardFile f{p->folder, p->name, 0};
        free(data);
        return std::optional<CardFile>(f);
      }
      if (data) free(data);
    }
  }

  // Polls the card every 100 ms for a file not seen before (the listing at Open() is the baseline).
  Result<std::optional<CardFile>> PollFileAdded(MonoNs deadline) {
    while (true) {
      gp_filesystem_reset(cam_->fs);  // libgphoto2 caches listings; ask the body again
      FR_ASSIGN_OR_RETURN(auto files, ListFiles());
      for (const auto& f : files) {
        if (seen_.insert(f.folder + "/" + f.name).second) return std::optional<CardFile>(f);
      }
      if (NowMono() >= deadline) return std::optional<CardFile>();
      SleepUntilMono(std::min(deadline, NowMono() + 100 * kNsPerMs));
    }
  }

  Result<std::string> ReadFile(const CardFile& f) override {
    FR_RETURN_IF_ERROR(Ready());
    CameraFile* file = nullptr;
    FR_RETURN_IF_ERROR(Gp(gp_file_new(&file), "gp_file_new"));
    Status st = Gp(gp_camera_file_get(cam_, f.folder.c_str(), f.name.c_str(), GP_FILE_TYPE_NORMAL, file, ctx_),
                   fmt::format("downloading {}/{}", f.folder, f.name));
    std::string out;
    if (st.ok()) {
      const char* data = nullptr;
      unsigned long size = 0;
      st = Gp(gp_file_get_data_and_size(file, &data, &size), "file data");
      if (st.ok()) out.assign(data, size);
    }
    gp_file_unref(file);
    FR_RETURN_IF_ERROR(st);
    return out;
  }

  // libgphoto2 hands a handler-backed CameraFile each block as it reads it off the body (gp_file_append
  // calls the handler's write), so the pieces reach the sink during the transfer, not after it.
  Status ReadFileTo(const CardFile& f, const PieceSink& sink) override {
    FR_RETURN_IF_ERROR(Ready());
    struct Stream {
      const PieceSink* sink;
      uint64_t bytes = 0;
      Status failed = OkStatus();
    } stream{&sink};
    static CameraFileHandler handler = {
        [](void* priv, uint64_t* size) {
          *size = static_cast<Stream*>(priv)->bytes;
          return GP_OK;
        },
        [](void*, unsigned char*, uint64_t*) { return GP_ERROR_NOT_SUPPORTED; },  // write-only
        [](void* priv, unsigned char* data, uint64_t* len) {
          auto* s = static_cast<Stream*>(priv);
          Status st = (*s->sink)(std::string_view(reinterpret_cast<const char*>(data), static_cast<size_t>(*len)));
          if (!st.ok()) {
            s->failed = st;
            return GP_ERROR_IO_WRITE;
          }
          s->bytes += *len;
          return GP_OK;
        }};
    CameraFile* file = nullptr;
    FR_RETURN_IF_ERROR(Gp(gp_file_new_from_handler(&file, &handler, &stream), "gp_file_new_from_handler"));
    Status st = Gp(gp_camera_file_get(cam_, f.folder.c_str(), f.name.c_str(), GP_FILE_TYPE_NORMAL, file, ctx_),
                   fmt::format("downloading {}/{}", f.folder, f.name));
    gp_file_unref(file);
    FR_RETURN_IF_ERROR(stream.failed);  // the host's side failed, not the body
    return st;
  }

  Status DeleteFile(const CardFile& f) override {
    FR_RETURN_IF_ERROR(Ready());
    return Gp(gp_camera_file_delete(cam_, f.folder.c_str(), f.name.c_str(), ctx_),
              fmt::format("deleting {}/{}", f.folder, f.name));
  }

 private:
  Status Ready() const {
    if (!cam_) return MakeError(ErrorCode::kFailedPrecondition, "camera is not open");
    return OkStatus();
  }

  // A config widget's value as text, or nullopt when the body has none: text, radio and menu widgets
  // as they are, a toggle as "0" / "1", a range as its number, a date as seconds since the epoch.
  std::optional<std::string> GetText(const char* name) {
    CameraWidget* w = nullptr;
    if (gp_camera_get_single_config(cam_, name, &w, ctx_) < GP_OK) return std::nullopt;
    std::optional<std::string> out;
    CameraWidgetType type;
    if (gp_widget_get_type(w, &type) >= GP_OK) {
      if (type == GP_WIDGET_TEXT || type == GP_WIDGET_RADIO || type == GP_WIDGET_MENU) {
        const char* v = nullptr;
        if (gp_widget_get_value(w, &v) >= GP_OK && v) out = v;
      } else if (type == GP_WIDGET_TOGGLE || type == GP_WIDGET_DATE) {
        int v = 0;
        if (gp_widget_get_value(w, &v) >= GP_OK) out = type == GP_WIDGET_TOGGLE ? (v ? "1" : "0") : std::to_string(v);
      } else if (type == GP_WIDGET_RANGE) {
        float v = 0;
        if (gp_widget_get_value(w, &v) >= GP_OK) out = fmt::format("{:g}", v);
      }
    }
    gp_widget_free(w);
    return out;
  }

  Status Walk(const std::string& folder, int depth, std::vector<CardFile>* out) {
    if (depth > 8) return OkStatus();
    CameraList* list = nullptr;
    FR_RETURN_IF_ERROR(Gp(gp_list_new(&list), "gp_list_new"));
    Status st = Gp(gp_camera_folder_list_files(cam_, folder.c_str(), list, ctx_), "listing " + folder);
    for (int i = 0; st.ok() && i < gp_list_count(list); ++i) {
      const char* name = nullptr;
      gp_list_get_name(list, i, &name);
      CardFile f{folder, name, 0};
      CameraFileInfo info;
      if (gp_camera_file_get_info(cam_, folder.c_str(), name, &info, ctx_) >= GP_OK &&
          (info.file.fields & GP_FILE_INFO_SIZE)) {
        f.bytes = info.file.size;
      }
      out->push_back(f);
    }
    gp_list_reset(list);
    if (st.ok()) st = Gp(gp_camera_folder_list_folders(cam_, folder.c_str(), list, ctx_), "listing " + folder);
    std::vector<std::string> subs;
    for (int i = 0; st.ok() && i < gp_list_count(list); ++i) {
      const char* name = nullptr;
      gp_list_get_name(list, i, &name);
      subs.push_back(folder == "/" ? "/" + std::string(name) : folder + "/" + name);
    }
    gp_list_free(list);
    FR_RETURN_IF_ERROR(st);
    for (const auto& s : subs) FR_RETURN_IF_ERROR(Walk(s, depth + 1, out));
    return OkStatus();
  }

  CameraSpec spec_;
  std::set<std::string> set_keys_;  // config keys written through SetSetting: GetStatus reads them back
  ::Camera* cam_ = nullptr;
  GPContext* ctx_ = nullptr;
  bool poll_for_files_ = false;    // the driver has no wait_for_event
  std::set<std::string> seen_;     // "folder/name" of files already reported or present at Open()
};

}  // namespace

Result<std::unique_ptr<Camera>> MakeGphoto2Camera(const CameraSpec& spec) {
  if (spec.usb_port.rfind("usb:", 0) != 0 && spec.usb_port.rfind("disk:", 0) != 0 &&
      spec.usb_port.rfind("ptpip:", 0) != 0) {
    return MakeError(ErrorCode::kInvalidArgument, fmt::format("camera {}: port '{}' is not a libgphoto2 port",
                                                              spec.position, spec.usb_port));
  }
  return std::unique_ptr<Camera>(new Gphoto2Camera(spec));
}

}  // namespace facerig::rigd
