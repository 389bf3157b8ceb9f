#pragma once
// The ThreadTeam an object owns (dem/thread_team.hpp), as a member that does not need the team's
// definition: headers that hold one stay independent of how the team works.
#include <memory>

namespace dem {

class ThreadTeam;

/// A ThreadTeam owned by one object, made on first use with the size asked then; copying the owner
/// gives the copy no team (it makes its own), so two objects never share threads.
class ThreadTeamSlot {
 public:
  ThreadTeamSlot();
  ~ThreadTeamSlot();
  ThreadTeamSlot(const ThreadTeamSlot&);
  ThreadTeamSlot& operator=(const ThreadTeamSlot&);
  ThreadTeamSlot(ThreadTeamSlot&&) noexcept;
  ThreadTeamSlot& operator=(ThreadTeamSlot&&) noexcept;

  /// The team of `threads` threads (made, or remade when the size changed).
  ThreadTeam& get(int threads);

 private:
  std::unique_ptr<ThreadTeam> team_;
};

}  // namespace dem
