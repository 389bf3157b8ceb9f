#pragma once
// What a store call refuses with, for the server's unit tests: the RequestError's code or message
// (a test failure when nothing is thrown).
#include <gtest/gtest.h>

#include <string>

#include "request_error.hpp"

namespace dem::server::test {

template <class F>
RequestError::Code request_error_code(F&& f) {
  try {
    f();
  } catch (const RequestError& e) {
    return e.code();
  }
  ADD_FAILURE() << "no RequestError thrown";
  return RequestError::Code::InvalidArgument;
}

template <class F>
std::string request_error_message(F&& f) {
  try {
    f();
  } catch (const RequestError& e) {
    return e.what();
  }
  ADD_FAILURE() << "no RequestError thrown";
  return {};
}

}  // namespace dem::server::test
