# expect: the mission file is empty
