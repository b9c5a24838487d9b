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

RxResult Reassembler::push(const can::CanFrame& frame) noexcept {
  ++counters_.frames;
  if (!frame.extended) return reject(RxReject::kNotExtended);
  if (frame.dlc == 0 || frame.dlc > can::kMaxDataLength) return reject(RxReject::kEmptyFrame);
  const CanIdFields id = parse_can_id(frame.id);
  const bool service =
      id.kind == TransferKind::kServiceRequest || id.kind == TransferKind::kServiceResponse;
  const bool anonymous = id.kind == TransferKind::kAnonymousMessage;
  if (service) {
    if (config_.local_node == 0 && !config_.promiscuous) return reject(RxReject::kServiceFrame);
    if (!config_.promiscuous && id.destination_node != config_.local_node) {
      return reject(RxReject::kOtherDestination);
    }
  }
  if (!anonymous && !accepted_.test(id.source_node)) return reject(RxReject::kSourceFiltered);
  const std::size_t type_index = find_type(id.data_type_id, service);
  if (type_index == types_.size()) {
    return reject(service     ? RxReject::kUnknownService
                  : anonymous ? RxReject::kAnonymous
                              : RxReject::kUnknownDataType);
  }
  const DataType& type = types_[type_index];
  const std::size_t max_payload = type.max_payload_for(id.kind == TransferKind::kServiceResponse);

  const std::uint64_t now = frame.timestamp_us;
  const TailByte tail = parse_tail_byte(frame.data[frame.dlc - 1U]);
  const std::size_t n = frame.dlc - 1U;  // payload bytes in this frame

  if (anonymous && !(tail.start_of_transfer && tail.end_of_transfer)) {
    return reject(RxReject::kAnonymous);  // every anonymous node shares source 0: no sessions
  }
  Session* s =
      anonymous ? nullptr : find(id.source_node, id.data_type_id, id.kind, id.destination_node);
  if (s != nullptr && stale(*s, now)) {
    if (s->in_progress) ++counters_.timeout;
    *s = Session{};
    s = nullptr;
  }

  RxResult out;
  out.transfer.data_type_id = id.data_type_id;
  out.transfer.source_node = id.source_node;
  out.transfer.priority = id.priority;
  out.transfer.transfer_id = tail.transfer_id;
  out.transfer.type = &type;
  out.transfer.kind = id.kind;
  out.transfer.destination_node = id.destination_node;

  if (tail.start_of_transfer && tail.end_of_transfer) {
    if (tail.toggle) return reject(RxReject::kWrongToggle);
    if (n > max_payload) return reject(RxReject::kTooLong);
    if (s != nullptr && s->in_progress) {
      ++counters_.interrupted;
      s->in_progress = false;
    }
    std::copy_n(frame.data.begin(), n, single_.begin());
    ++counters_.transfers;
    ++counters_.single_frame_transfers;
    count_kind(id.kind);
    out.status = RxStatus::kTransfer;
    out.transfer.timestamp_us = now;
    out.transfer.last_frame_us = now;
    out.transfer.frame_count = 1;
    out.transfer.payload = std::span<const std::uint8_t>(single_.data(), n);
    return out;
  }

  if (tail.start_of_transfer) {
    if (tail.toggle) return reject(RxReject::kWrongToggle);
    if (s != nullptr && !s->in_progress && s->has_last_tid && s->transfer_id == tail.transfer_id) {
      return reject(RxReject::kUnexpectedTransferId);  // a repeat of the last transfer
    }
    if (frame.dlc < 4) return reject(RxReject::kShortFrame);
    if (n - 2U > max_payload) return reject(RxReject::kTooLong);
    if (s == nullptr) {
      s = allocate(now);
      if (s == nullptr) return reject(RxReject::kNoFreeSlot);
      *s = Session{};
      s->used = true;
      s->source_node = id.source_node;
      s->data_type_id = id.data_type_id;
      s->kind = id.kind;
      s->destination = id.destination_node;
    } else if (s->in_progress) {
      ++counters_.interrupted;
    }
    s->in_progress = true;
    s->has_last_tid = true;
    s->transfer_id = tail.transfer_id;
    s->priority = id.priority;
    s->type_index = type_index;
    s->next_toggle = true;
    s->crc_expected = static_cast<std::uint16_t>(frame.data[0] | (frame.data[1] << 8U));
    const std::span<const std::uint8_t> bytes(frame.data.data() + 2, n - 2U);
    s->crc_running = crc16_add(crc16_add_signature(kCrcInitial, type.signature), bytes);
    std::copy(bytes.begin(), bytes.end(), buffer(*s));
    s->length = bytes.size();
    s->frames = 1;
    s->start_us = now;
    touch(*s, now);
    return out;  // kAccepted
  }

  // Middle or last frame.
  if (s == nullptr || !s->in_progress) return reject(RxReject::kMissedStart);
  if (tail.toggle != s->next_toggle) return reject(RxReject::kWrongToggle);
  if (tail.transfer_id != s->transfer_id) return reject(RxReject::kUnexpectedTransferId);
  if (s->length + n > max_payload) {
    s->in_progress = false;
    return reject(RxReject::kTooLong);
  }
  const std::span<const std::uint8_t> bytes(frame.data.data(), n);
  std::copy(bytes.begin(), bytes.end(), buffer(*s) + s->length);
  s->length += n;
  s->crc_running = crc16_add(s->crc_running, bytes);
  s->next_toggle = !s->next_toggle;
  touch(*s, now);
  ++s->frames;
  if (!tail.end_of_transfer) return out;  // kAccepted

  s->in_progress = false;
  if (s->crc_running != s->crc_expected) return reject(RxReject::kBadCrc);
  ++counters_.transfers;
  ++counters_.multi_frame_transfers;
  count_kind(id.kind);
  out.status = RxStatus::kTransfer;
  out.transfer.timestamp_us = s->start_us;
  out.transfer.last_frame_us = now;
  out.transfer.priority = s->priority;
  out.transfer.frame_count = s->frames;
  out.transfer.payload = std::span<const std::uint8_t>(buffer(*s), s->length);
  return out;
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
