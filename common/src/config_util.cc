#include "fls/common/config_util.h"

#include <google/protobuf/descriptor.h>
#include <google/protobuf/io/tokenizer.h>
#include <google/protobuf/text_format.h>
#include <sys/stat.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>

#include "fls/common/limits.h"

namespace fls {
namespace {

namespace pb = google::protobuf;

// Line `line` (0-based) of `text`, trimmed, at most 80 characters; "" if there is none.
std::string LineOf(const std::string& text, int line) {
  size_t at = 0;
  for (int i = 0; i < line && at != std::string::npos; ++i) {
    at = text.find('\n', at);
    if (at != std::string::npos) ++at;
  }
  if (at == std::string::npos || at >= text.size()) return "";
  std::string l = text.substr(at, text.find('\n', at) - at);
  const size_t first = l.find_first_not_of(" \t\r");
  if (first == std::string::npos) return "";
  l = l.substr(first, l.find_last_not_of(" \t\r") + 1 - first);
  return l.size() > 80 ? l.substr(0, 77) + "..." : l;
}

class FirstErrorCollector : public pb::io::ErrorCollector {
 public:
  explicit FirstErrorCollector(const std::string& text) : text_(text) {}
  // The first error, with the line it is on, so a bad value names its field too ("Expected
  // integer, got: many" alone does not).
  void AddError(int line, pb::io::ColumnNumber column, const std::string& message) override {
    if (!error_.empty()) return;
    error_ = "line " + std::to_string(line + 1) + ", column " + std::to_string(column + 1) + ": " +
             message;
    if (const std::string l = LineOf(text_, line); !l.empty()) error_ += " (in '" + l + "')";
  }
  void AddWarning(int, pb::io::ColumnNumber, const std::string&) override {}
  const std::string& error() const { return error_; }

 private:
  const std::string& text_;
  std::string error_;
};

}  // namespace

Status ParseTextConfig(const std::string& text, const std::string& source, pb::Message* message) {
  message->Clear();
  FirstErrorCollector errors(text);
  pb::TextFormat::Parser parser;
  parser.RecordErrorsTo(&errors);
  if (!parser.ParseFromString(text, message)) {
    return Status::InvalidArgument(
        source + ": " +
        (errors.error().empty() ? "not a valid " + message->GetTypeName() : errors.error()));
  }
  return Status::Ok();
}

Result<std::string> ReadConfigText(const std::string& path, uint64_t max_bytes) {
  // Only a regular file: a directory reads as empty (the defaults would run unsaid), and a
  // device or a pipe (/dev/zero, /dev/urandom, a FIFO) never ends.
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) {
    return Status::NotFound(path + ": cannot open config file: " + std::strerror(errno));
  }
  if (!S_ISREG(st.st_mode)) {
    const char* kind = S_ISDIR(st.st_mode)    ? "a directory"
                       : S_ISCHR(st.st_mode)  ? "a character device"
                       : S_ISBLK(st.st_mode)  ? "a block device"
                       : S_ISFIFO(st.st_mode) ? "a pipe"
                       : S_ISSOCK(st.st_mode) ? "a socket"
                                              : "not a regular file";
    return Status::InvalidArgument(path + ": cannot open config file: it is " + kind);
  }
  auto too_big = [&](uint64_t size) {
    return Status::InvalidArgument(path + ": config file of " + std::to_string(size) +
                                   " bytes or more; the limit is " + std::to_string(max_bytes));
  };
  if (static_cast<uint64_t>(st.st_size) > max_bytes) return too_big(st.st_size);
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::NotFound(path + ": cannot open config file: " + std::strerror(errno));
  std::string text(max_bytes + 1, '\0');  // One more than allowed: a file that grew is seen.
  in.read(text.data(), static_cast<std::streamsize>(text.size()));
  if (in.bad()) return Status::IoError(path + ": read failed");
  text.resize(static_cast<size_t>(in.gcount()));
  if (text.size() > max_bytes) return too_big(text.size());
  return text;
}

Status LoadTextConfig(const std::string& path, pb::Message* message) {
  auto text = ReadConfigText(path);
  if (!text.ok()) return text.status();
  return ParseTextConfig(*text, path, message);
}

std::string WhereConfigSets(const std::string& path, const pb::Message& prototype,
                            const std::string& message) {
  const size_t name_end = message.find_first_not_of("abcdefghijklmnopqrstuvwxyz0123456789_.");
  const std::string name = message.substr(0, name_end);
  if (name.empty()) return "";
  auto text = ReadConfigText(path);
  if (!text.ok()) return "";
  std::unique_ptr<pb::Message> parsed(prototype.New());
  pb::TextFormat::ParseInfoTree tree;
  pb::TextFormat::Parser parser;
  parser.WriteLocationsTo(&tree);
  FirstErrorCollector quiet(*text);
  parser.RecordErrorsTo(&quiet);
  if (!parser.ParseFromString(*text, parsed.get())) return "";
  // Down the dotted name as far as the file goes; the deepest field it sets is the answer.
  const pb::Descriptor* d = parsed->GetDescriptor();
  const pb::TextFormat::ParseInfoTree* at = &tree;
  std::string found;
  int line = -1;
  size_t begin = 0;
  while (d && at && begin < name.size()) {
    const size_t dot = name.find('.', begin);
    const std::string part = name.substr(begin, dot == std::string::npos ? dot : dot - begin);
    const pb::FieldDescriptor* f = d->FindFieldByName(part);
    if (!f) break;
    const pb::TextFormat::ParseLocation loc = at->GetLocation(f, f->is_repeated() ? 0 : -1);
    if (loc.line < 0) break;
    line = loc.line;
    found = name.substr(0, dot);
    if (dot == std::string::npos || f->cpp_type() != pb::FieldDescriptor::CPPTYPE_MESSAGE) break;
    at = at->GetTreeForNested(f, f->is_repeated() ? 0 : -1);
    d = f->message_type();
    begin = dot + 1;
  }
  if (line < 0) return "";
  return " (" + path + " line " + std::to_string(line + 1) + " sets " + found + ")";
}

void FillDefaults(pb::Message* message) {
  const pb::Descriptor* d = message->GetDescriptor();
  const pb::Reflection* r = message->GetReflection();
  for (int i = 0; i < d->field_count(); ++i) {
    const pb::FieldDescriptor* f = d->field(i);
    if (f->is_repeated()) {
      if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_MESSAGE) {
        for (int k = 0; k < r->FieldSize(*message, f); ++k) {
          FillDefaults(r->MutableRepeatedMessage(message, f, k));
        }
      }
      continue;
    }
    if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_MESSAGE) {
      FillDefaults(r->MutableMessage(message, f));
      continue;
    }
    if (r->HasField(*message, f) || !f->has_default_value()) continue;
    switch (f->cpp_type()) {
      case pb::FieldDescriptor::CPPTYPE_INT32:
        r->SetInt32(message, f, f->default_value_int32());
        break;
      case pb::FieldDescriptor::CPPTYPE_INT64:
        r->SetInt64(message, f, f->default_value_int64());
        break;
      case pb::FieldDescriptor::CPPTYPE_UINT32:
        r->SetUInt32(message, f, f->default_value_uint32());
        break;
      case pb::FieldDescriptor::CPPTYPE_UINT64:
        r->SetUInt64(message, f, f->default_value_uint64());
        break;
      case pb::FieldDescriptor::CPPTYPE_DOUBLE:
        r->SetDouble(message, f, f->default_value_double());
        break;
      case pb::FieldDescriptor::CPPTYPE_FLOAT:
        r->SetFloat(message, f, f->default_value_float());
        break;
      case pb::FieldDescriptor::CPPTYPE_BOOL:
        r->SetBool(message, f, f->default_value_bool());
        break;
      case pb::FieldDescriptor::CPPTYPE_ENUM:
        r->SetEnum(message, f, f->default_value_enum());
        break;
      case pb::FieldDescriptor::CPPTYPE_STRING:
        r->SetString(message, f, f->default_value_string());
        break;
      case pb::FieldDescriptor::CPPTYPE_MESSAGE:
        break;
    }
  }
}

std::string ConfigToText(const pb::Message& message) {
  std::unique_ptr<pb::Message> copy(message.New());
  copy->CopyFrom(message);
  FillDefaults(copy.get());
  std::string text;
  pb::TextFormat::PrintToString(*copy, &text);
  return text;
}

}  // namespace fls
