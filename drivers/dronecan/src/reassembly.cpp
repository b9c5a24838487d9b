#include "axisbench/dronecan/reassembly.hpp"

#include <algorithm>
#include <stdexcept>
#include <string>

namespace axisbench::dronecan {

const char* to_string(RxReject reason) noexcept {
  switch (reason) {
    case RxReject::kNone:
      return "none";
    case RxReject::kNotExtended:
      return "not_extended";
    case RxReject::kEmptyFrame:
      return "empty_frame";
    case RxReject::kServiceFrame:
      return "service_ignored";
    case RxReject::kAnonymous:
      return "anonymous";
    case RxReject::kSourceFiltered:
      return "source_filtered";
    case RxReject::kUnknownDataType:
      return "unknown_data_type";
    case RxReject::kNoFreeSlot:
      return "no_free_slot";
    case RxReject::kMissedStart:
      return "missed_start";
    case RxReject::kWrongToggle:
      return "wrong_toggle";
    case RxReject::kUnexpectedTransferId:
      return "unexpected_transfer_id";
    case RxReject::kShortFrame:
      return "short_frame";
    case RxReject::kTooLong:
      return "too_long";
    case RxReject::kBadCrc:
      return "bad_crc";
    case RxReject::kOtherDestination:
      return "other_destination";
    case RxReject::kUnknownService:
      return "unknown_service";
  }
  return "unknown";
}

std::uint64_t RxCounters::count(RxReject reason) const noexcept {
  switch (reason) {
    case RxReject::kNone:
      return 0;
    case RxReject::kNotExtended:
      return not_extended;
    case RxReject::kEmptyFrame:
      return empty_frame;
    case RxReject::kServiceFrame:
      return service_ignored;
    case RxReject::kAnonymous:
      return anonymous;
    case RxReject::kSourceFiltered:
      return source_filtered;
    case RxReject::kUnknownDataType:
      return unknown_data_type;
    case RxReject::kNoFreeSlot:
      return no_free_slot;
    case RxReject::kMissedStart:
      return missed_start;
    case RxReject::kWrongToggle:
      return wrong_toggle;
    case RxReject::kUnexpectedTransferId:
      return unexpected_transfer_id;
    case RxReject::kShortFrame:
      return short_frame;
    case RxReject::kTooLong:
      return too_long;
    case RxReject::kBadCrc:
      return bad_crc;
    case RxReject::kOtherDestination:
      return other_destination;
    case RxReject::kUnknownService:
      return unknown_service;
  }
  return 0;
}

std::uint64_t RxCounters::rejected() const noexcept {
  return not_extended + empty_frame + service_ignored + anonymous + source_filtered +
         unknown_data_type + no_free_slot + missed_start + wrong_toggle + unexpected_transfer_id +
         short_frame + too_long + bad_crc + other_destination + unknown_service;
}

std::array<std::pair<std::string_view, std::uint64_t>, 24> RxCounters::named() const noexcept {
  return {{{"frames", frames},
           {"transfers", transfers},
           {"single_frame_transfers", single_frame_transfers},
           {"multi_frame_transfers", multi_frame_transfers},
           {"not_extended", not_extended},
           {"empty_frame", empty_frame},
           {"service_ignored", service_ignored},
           {"anonymous", anonymous},
           {"source_filtered", source_filtered},
           {"unknown_data_type", unknown_data_type},
           {"no_free_slot", no_free_slot},
           {"missed_start", missed_start},
           {"wrong_toggle", wrong_toggle},
           {"unexpected_transfer_id", unexpected_transfer_id},
           {"short_frame", short_frame},
           {"too_long", too_long},
           {"bad_crc", bad_crc},
           {"timeout", timeout},
           {"interrupted", interrupted},
           {"other_destination", other_destination},
           {"unknown_service", unknown_service},
           {"anonymous_transfers", anonymous_transfers},
           {"service_requests", service_requests},
           {"service_responses", service_responses}}};
}

Reassembler::Reassembler(std::span<const DataType> types, ReassemblerConfig config)
    : config_(config), types_(types.begin(), types.end()) {
  if (types_.empty()) throw std::invalid_argument("dronecan reassembler: no data types");
  if (config_.max_sessions == 0) {
    throw std::invalid_argument("dronecan reassembler: max_sessions must be at least 1");
  }
  if (config_.local_node > kMaxNodeId) {
    throw std::invalid_argument("dronecan reassembler: local_node must be 0..127, got " +
                                std::to_string(config_.local_node));
  }
  for (std::size_t i = 0; i < types_.size(); ++i) {
    const DataType& t = types_[i];
    // A service's request may be empty (GetNodeInfo), its response not.
    if ((t.service ? t.max_response_payload : t.max_payload) == 0) {
      throw std::invalid_argument("dronecan reassembler: data type " + std::to_string(t.id) +
                                  " has max_payload 0");
    }
    if (t.service && t.id > 0xFF) {
      throw std::invalid_argument("dronecan reassembler: service type id " + std::to_string(t.id) +
                                  " does not fit 8 bits");
    }
    for (std::size_t j = 0; j < i; ++j) {
      if (types_[j].id == t.id && types_[j].service == t.service) {
        throw std::invalid_argument(std::string("dronecan reassembler: ") +
                                    (t.service ? "service" : "data") + " type id " +
                                    std::to_string(t.id) + " registered twice");
      }
    }
    slot_size_ = std::max({slot_size_, t.max_payload, t.max_response_payload});
  }
  sessions_.resize(config_.max_sessions);
  storage_.resize(config_.max_sessions * slot_size_);
  accepted_.set();
}

RxResult Reassembler::reject(RxReject reason) noexcept {
  switch (reason) {
    case RxReject::kNone:
      break;
    case RxReject::kNotExtended:
      ++counters_.not_extended;
      break;
    case RxReject::kEmptyFrame:
      ++counters_.empty_frame;
      break;
    case RxReject::kServiceFrame:
      ++counters_.service_ignored;
      break;
    case RxReject::kAnonymous:
      ++counters_.anonymous;
      break;
    case RxReject::kSourceFiltered:
      ++counters_.source_filtered;
      break;
    case RxReject::kUnknownDataType:
      ++counters_.unknown_data_type;
      break;
    case RxReject::kNoFreeSlot:
      ++counters_.no_free_slot;
      break;
    case RxReject::kMissedStart:
      ++counters_.missed_start;
      break;
    case RxReject::kWrongToggle:
      ++counters_.wrong_toggle;
      break;
    case RxReject::kUnexpectedTransferId:
      ++counters_.unexpected_transfer_id;
      break;
    case RxReject::kShortFrame:
      ++counters_.short_frame;
      break;
    case RxReject::kTooLong:
      ++counters_.too_long;
      break;
    case RxReject::kBadCrc:
      ++counters_.bad_crc;
      break;
    case RxReject::kOtherDestination:
      ++counters_.other_destination;
      break;
    case RxReject::kUnknownService:
      ++counters_.unknown_service;
      break;
  }
  RxResult r;
  r.status = RxStatus::kRejected;
  r.reject = reason;
  return r;
}

bool Reassembler::stale(const Session& s, std::uint64_t now_us) const noexcept {
  return now_us > s.last_us && now_us - s.last_us > config_.transfer_timeout_us;
}

Reassembler::Session* Reassembler::find(std::uint8_t source, std::uint16_t data_type_id,
                                        TransferKind kind, std::uint8_t destination) noexcept {
  for (Session& s : sessions_) {
    if (s.used && s.source_node == source && s.data_type_id == data_type_id && s.kind == kind &&
        s.destination == destination) {
      return &s;
    }
  }
  return nullptr;
}

std::size_t Reassembler::find_type(std::uint16_t id, bool service) const noexcept {
  for (std::size_t i = 0; i < types_.size(); ++i) {
    if (types_[i].id == id && types_[i].service == service) return i;
  }
  return types_.size();
}

void Reassembler::set_local_node(std::uint8_t node) noexcept {
  if (node > kMaxNodeId || node == config_.local_node) return;
  for (Session& s : sessions_) {
    const bool service =
        s.kind == TransferKind::kServiceRequest || s.kind == TransferKind::kServiceResponse;
    if (s.used && service && !config_.promiscuous) s = Session{};
  }
  config_.local_node = node;
}

Reassembler::Session* Reassembler::allocate(std::uint64_t now_us) noexcept {
  // A free session first; else reclaim a stale one; else the least recently used idle one
  // (it only loses duplicate detection). Sessions with a live transfer are never taken.
  Session* idle = nullptr;
  for (Session& s : sessions_) {
    if (!s.used) return &s;
  }
  for (Session& s : sessions_) {
    if (stale(s, now_us)) {
      if (s.in_progress) ++counters_.timeout;
      return &s;
    }
    if (!s.in_progress && (idle == nullptr || s.last_us < idle->last_us)) idle = &s;
  }
  return idle;
}

std::uint8_t* Reassembler::buffer(const Session& s) noexcept {
  const auto index = static_cast<std::size_t>(&s - sessions_.data());
  return storage_.data() + index * slot_size_;
}

void Reassembler::count_kind(TransferKind kind) noexcept {
  switch (kind) {
    case TransferKind::kMessage:
      break;
    case TransferKind::kAnonymousMessage:
      ++counters_.anonymous_transfers;
      break;
    case TransferKind::kServiceRequest:
      ++counters_.service_requests;
      break;
    case TransferKind::kServiceResponse:
      ++counters_.service_responses;
      break;
  }
}

RxReject Reassembler::route(const can::CanFrame& frame, Incoming& in) const noexcept {
  if (!frame.extended) return RxReject::kNotExtended;
  if (frame.dlc == 0 || frame.dlc > can::kMaxDataLength) return RxReject::kEmptyFrame;
  in.id = parse_can_id(frame.id);
  const bool service =
      in.id.kind == TransferKind::kServiceRequest || in.id.kind == TransferKind::kServiceResponse;
  in.anonymous = in.id.kind == TransferKind::kAnonymousMessage;
  if (service) {
    if (config_.local_node == 0 && !config_.promiscuous) return RxReject::kServiceFrame;
    if (!config_.promiscuous && in.id.destination_node != config_.local_node) {
      return RxReject::kOtherDestination;
    }
  }
  if (!in.anonymous && !accepted_.test(in.id.source_node)) return RxReject::kSourceFiltered;
  in.type_index = find_type(in.id.data_type_id, service);
  if (in.type_index == types_.size()) {
    return service        ? RxReject::kUnknownService
           : in.anonymous ? RxReject::kAnonymous
                          : RxReject::kUnknownDataType;
  }
  in.max_payload =
      types_[in.type_index].max_payload_for(in.id.kind == TransferKind::kServiceResponse);
  in.now_us = frame.timestamp_us;
  in.tail = parse_tail_byte(frame.data[frame.dlc - 1U]);
  in.payload = std::span<const std::uint8_t>(frame.data.data(), frame.dlc - 1U);
  if (in.anonymous && !(in.tail.start_of_transfer && in.tail.end_of_transfer)) {
    return RxReject::kAnonymous;  // every anonymous node shares source 0: no sessions
  }
  return RxReject::kNone;
}

Reassembler::Session* Reassembler::live_session(const Incoming& in) noexcept {
  if (in.anonymous) return nullptr;
  Session* s = find(in.id.source_node, in.id.data_type_id, in.id.kind, in.id.destination_node);
  if (s != nullptr && stale(*s, in.now_us)) {
    if (s->in_progress) ++counters_.timeout;
    *s = Session{};
    s = nullptr;
  }
  return s;
}

RxResult Reassembler::accepted(const Incoming& in) const noexcept {
  RxResult out;
  out.transfer.data_type_id = in.id.data_type_id;
  out.transfer.source_node = in.id.source_node;
  out.transfer.priority = in.id.priority;
  out.transfer.transfer_id = in.tail.transfer_id;
  out.transfer.type = &types_[in.type_index];
  out.transfer.kind = in.id.kind;
  out.transfer.destination_node = in.id.destination_node;
  return out;
}

RxResult Reassembler::single_frame(const Incoming& in, Session* s) noexcept {
  const std::size_t n = in.payload.size();
  if (in.tail.toggle) return reject(RxReject::kWrongToggle);
  if (n > in.max_payload) return reject(RxReject::kTooLong);
  if (s != nullptr && s->in_progress) {
    ++counters_.interrupted;
    s->in_progress = false;
  }
  std::copy_n(in.payload.begin(), n, single_.begin());
  ++counters_.transfers;
  ++counters_.single_frame_transfers;
  count_kind(in.id.kind);
  RxResult out = accepted(in);
  out.status = RxStatus::kTransfer;
  out.transfer.timestamp_us = in.now_us;
  out.transfer.last_frame_us = in.now_us;
  out.transfer.frame_count = 1;
  out.transfer.payload = std::span<const std::uint8_t>(single_.data(), n);
  return out;
}

Reassembler::Session* Reassembler::open_session(const Incoming& in) noexcept {
  Session* s = allocate(in.now_us);
  if (s == nullptr) return nullptr;
  *s = Session{};
  s->used = true;
  s->source_node = in.id.source_node;
  s->data_type_id = in.id.data_type_id;
  s->kind = in.id.kind;
  s->destination = in.id.destination_node;
  return s;
}

RxResult Reassembler::start_frame(const Incoming& in, Session* s) noexcept {
  if (in.tail.toggle) return reject(RxReject::kWrongToggle);
  if (s != nullptr && !s->in_progress && s->has_last_tid && s->transfer_id == in.tail.transfer_id) {
    return reject(RxReject::kUnexpectedTransferId);  // a repeat of the last transfer
  }
  if (in.payload.size() < 3) return reject(RxReject::kShortFrame);  // dlc < 4: CRC + 1 byte
  if (in.payload.size() - 2U > in.max_payload) return reject(RxReject::kTooLong);
  if (s == nullptr) {
    s = open_session(in);
    if (s == nullptr) return reject(RxReject::kNoFreeSlot);
  } else if (s->in_progress) {
    ++counters_.interrupted;
  }
  s->in_progress = true;
  s->has_last_tid = true;
  s->transfer_id = in.tail.transfer_id;
  s->priority = in.id.priority;
  s->type_index = in.type_index;
  s->next_toggle = true;
  s->crc_expected = static_cast<std::uint16_t>(in.payload[0] | (in.payload[1] << 8U));
  const std::span<const std::uint8_t> bytes = in.payload.subspan(2);
  s->crc_running =
      crc16_add(crc16_add_signature(kCrcInitial, types_[in.type_index].signature), bytes);
  std::copy(bytes.begin(), bytes.end(), buffer(*s));
  s->length = bytes.size();
  s->frames = 1;
  s->start_us = in.now_us;
  touch(*s, in.now_us);
  return accepted(in);
}

RxResult Reassembler::next_frame(const Incoming& in, Session* s) noexcept {
  const std::size_t n = in.payload.size();
  if (s == nullptr || !s->in_progress) return reject(RxReject::kMissedStart);
  if (in.tail.toggle != s->next_toggle) return reject(RxReject::kWrongToggle);
  if (in.tail.transfer_id != s->transfer_id) return reject(RxReject::kUnexpectedTransferId);
  if (s->length + n > in.max_payload) {
    s->in_progress = false;
    return reject(RxReject::kTooLong);
  }
  std::copy(in.payload.begin(), in.payload.end(), buffer(*s) + s->length);
  s->length += n;
  s->crc_running = crc16_add(s->crc_running, in.payload);
  s->next_toggle = !s->next_toggle;
  touch(*s, in.now_us);
  ++s->frames;
  if (!in.tail.end_of_transfer) return accepted(in);

  s->in_progress = false;
  if (s->crc_running != s->crc_expected) return reject(RxReject::kBadCrc);
  ++counters_.transfers;
  ++counters_.multi_frame_transfers;
  count_kind(in.id.kind);
  RxResult out = accepted(in);
  out.status = RxStatus::kTransfer;
  out.transfer.timestamp_us = s->start_us;
  out.transfer.last_frame_us = in.now_us;
  out.transfer.priority = s->priority;
  out.transfer.frame_count = s->frames;
  out.transfer.payload = std::span<const std::uint8_t>(buffer(*s), s->length);
  return out;
}

RxResult Reassembler::push(const can::CanFrame& frame) noexcept {
  ++counters_.frames;
  Incoming in;
  if (const RxReject reason = route(frame, in); reason != RxReject::kNone) return reject(reason);
  Session* s = live_session(in);
  if (in.tail.start_of_transfer && in.tail.end_of_transfer) return single_frame(in, s);
  if (in.tail.start_of_transfer) return start_frame(in, s);
  return next_frame(in, s);  // a middle or the last frame
}

void Reassembler::touch(Session& s, std::uint64_t now_us) noexcept {
  s.last_us = now_us;
  const std::uint64_t deadline = now_us + config_.transfer_timeout_us;
  if (deadline < fresh_until_us_) fresh_until_us_ = deadline;
}

void Reassembler::expire(std::uint64_t now_us) noexcept {
  if (now_us <= fresh_until_us_) return;  // stale() needs now_us > last_us + timeout
  fresh_until_us_ = std::numeric_limits<std::uint64_t>::max();
  for (Session& s : sessions_) {
    if (!s.used) continue;
    if (stale(s, now_us)) {
      if (s.in_progress) ++counters_.timeout;
      s = Session{};
    } else {
      const std::uint64_t deadline = s.last_us + config_.transfer_timeout_us;
      if (deadline < fresh_until_us_) fresh_until_us_ = deadline;
    }
  }
}

std::size_t Reassembler::transfers_in_progress() const noexcept {
  return static_cast<std::size_t>(std::count_if(sessions_.begin(), sessions_.end(),
                                                [](const Session& s) { return s.in_progress; }));
}

void Reassembler::reset() noexcept {
  for (Session& s : sessions_) s = Session{};
}

}  // namespace axisbench::dronecan
