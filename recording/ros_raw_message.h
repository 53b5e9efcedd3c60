#pragma once

// ROS message traits for recording::RawMessage, so that already serialized
// bytes can be written with rosbag::Bag::write (tests, synthetic bags).

#include <ros/message_traits.h>
#include <ros/serialization.h>

#include <cstring>

#include "recording/ros_messages.h"

namespace ros {
namespace message_traits {
template <>
struct MD5Sum<treemorph::recording::RawMessage> {
  static const char* value(const treemorph::recording::RawMessage& m) {
    return m.type->md5sum;
  }
};
template <>
struct DataType<treemorph::recording::RawMessage> {
  static const char* value(const treemorph::recording::RawMessage& m) {
    return m.type->datatype;
  }
};
template <>
struct Definition<treemorph::recording::RawMessage> {
  static const char* value(const treemorph::recording::RawMessage& m) {
    return m.type->definition;
  }
};
}  // namespace message_traits

namespace serialization {
template <>
struct Serializer<treemorph::recording::RawMessage> {
  template <typename Stream>
  inline static void write(Stream& stream,
                           const treemorph::recording::RawMessage& m) {
    if (m.bytes.empty()) return;
    std::memcpy(stream.advance(static_cast<uint32_t>(m.bytes.size())),
                m.bytes.data(), m.bytes.size());
  }
  inline static uint32_t serializedLength(
      const treemorph::recording::RawMessage& m) {
    return static_cast<uint32_t>(m.bytes.size());
  }
};
}  // namespace serialization
}  // namespace ros
